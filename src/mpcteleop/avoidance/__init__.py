"""Assistance methods behind one interface: the MPC of chapters 4-5 and the baselines."""
