"""PFPN policies for td3."""
