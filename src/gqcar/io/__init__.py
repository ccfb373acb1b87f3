"""File formats at the package boundary: step-test CSV, car TOML, MODEL.json, RESULT.json.

Units are converted here and only here: the files speak mm, N/mm, N s/mm and
kg; everything inside :mod:`gqcar` is SI.  The formats are specified in
``docs/formats.md``.
"""
