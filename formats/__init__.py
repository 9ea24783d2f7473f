"""The on-disk contracts every rtiflow package shares, and nothing else.

One floor below the libraries: :mod:`dome`, :mod:`calib`, :mod:`encode`, :mod:`publish` and
:mod:`flows` may import it; it imports none of them (``tests/test_layering.py``).

===================  ===================================================================
module               contract
===================  ===================================================================
``formats.bundle``     the relight bundle schema: types, plane counts, limits, BundleInfo
``formats.info_json``  the text of ``info.json``: read, check, write
``formats.lp``         ``.lp`` light files: read, write, lights below the horizon
``formats.colour``     the sRGB transfer curve and relight's YCoCg
``formats.durable``    atomic, durable writes of files and folders (the fsync policy)
``formats.overlap``    no output may replace, delete or overwrite one of its inputs
``formats.jsonfile``   reading a JSON file with one error line naming the file
``formats.images``     the one image reader (8/16-bit PNG and TIFF, float TIFF, JPEG)
``formats.errors``     FormatError and one subclass per contract
===================  ===================================================================

Importing any of these modules has no side effect.
"""
