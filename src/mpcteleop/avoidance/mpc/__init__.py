"""The MPC autonomous subtask (chapters 4-5): closed-loop model (4.4)-(4.20), operator-force
forecast, the problem (4.21)-(4.23), (5.18), its SQP solver and the SLSQP reference, and the
assistance that runs it."""
