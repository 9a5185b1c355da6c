"""Household object generators (placeholder: filled in by the household-assets work)."""
