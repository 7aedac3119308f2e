"""Learning and planning the schedule of the assembly on the twin's MDP."""
