"""Reads a LAS file with lasio, the reference LAS reader, failing on any warning (Python
warnings or lasio's log records at WARNING and above), and prints its curves as JSON."""
import json
import logging
import sys
import warnings

import lasio


class Fail(logging.Handler):
    def emit(self, record):
        raise SystemExit(f"lasio logged {record.levelname}: {record.getMessage()}")


logging.getLogger("lasio").addHandler(Fail(level=logging.WARNING))
logging.getLogger("lasio").setLevel(logging.WARNING)
warnings.simplefilter("error")
las = lasio.read(sys.argv[1], ignore_header_errors=False)
out = {
    "version": str(las.version["VERS"].value),
    "wrap": str(las.version["WRAP"].value),
    "well": str(las.well["WELL"].value),
    "null": float(las.well["NULL"].value),
    "curves": {c.mnemonic: {"unit": c.unit, "data": [None if v != v else float(v) for v in c.data]} for c in las.curves},
}
json.dump(out, sys.stdout)
