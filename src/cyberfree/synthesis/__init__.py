"""Synthesis of low-complexity designs: Algorithm 1, Algorithm 2 and sensing first."""
