"""PFPN policies for tqc."""
