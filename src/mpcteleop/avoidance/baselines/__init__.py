"""The baseline assistances the MPC is compared with: a repulsive force field, Nav2-style stop
zones and a one-step CBF safety filter."""
