"""Controllers for the closed-loop harness: the region-scheduled MPC and the PI baseline."""
