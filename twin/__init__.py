"""The digital twin: draw.io workflow -> graph of gstates -> assembly MDP -> simulated environment."""
