"""Synthetic views and flights rendered from real orthophotos, with exact ground truth."""
