"""Operator commands of ``offboard`` that work on what a flight left behind (its logs)."""
