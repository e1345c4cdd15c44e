"""PFPN policies for sac."""
