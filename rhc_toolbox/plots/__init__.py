"""One function per figure; nothing here calls ``show()``. Imports
:mod:`rhc_toolbox.sim` (results) and below.
"""
