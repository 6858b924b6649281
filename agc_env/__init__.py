"""agc_env: a 2D town simulator for air-ground collaborative vision-and-language navigation."""
