"""server: the viser web app (the only place that imports viser)."""
