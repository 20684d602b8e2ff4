"""Minimum curvature by wellpathpy, an implementation nobody here wrote: reads
`md,inc,azi` rows (CSV, no header) from the file given, prints north, east, TVD and
dogleg severity (°/30 m) per station as JSON."""
import json
import sys

import numpy as np
from wellpathpy.mincurve import minimum_curvature

data = np.loadtxt(sys.argv[1], delimiter=",", ndmin=2)
tvd, north, east, dls = minimum_curvature(data[:, 0], data[:, 1], data[:, 2], course_length=30)
json.dump({"north": north.tolist(), "east": east.tolist(), "tvd": tvd.tolist(), "dls": dls.tolist()}, sys.stdout)
