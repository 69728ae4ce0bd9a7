"""Memory layer (L3): facility map, thermal baselines, personnel database."""
