"""PFPN policies for ppo_recurrent."""
