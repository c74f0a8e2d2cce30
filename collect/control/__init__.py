"""The controllers: DMPs refined by PI^BB (experiment 1, no simulator) and IK actions (experiment 2)."""
