"""PFPN policies for crossq."""
