"""Pictures (matplotlib's Figure API only, no pyplot): the only package importing matplotlib."""
