"""Dangerous and less dangerous reactions to misclassified contacts, and p_th sweeps."""
