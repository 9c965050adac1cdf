"""Importers of other datasets into the SHOWMe layout."""
