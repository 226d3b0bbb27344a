"""Controllers: the condensed MPC, its QP layer and the fallback LQR."""
