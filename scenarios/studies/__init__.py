"""Named studies shipped with the toolbox (``rhc-toolbox study NAME``): package data."""
