"""Parses a WITSML 1.4.1.1 trajectory with komle-plus's schema bindings (write schema: the
strict one, with the required elements) and prints its stations as JSON. pyxb validates on
parse: an element out of order, a missing required element or a unit outside the schema's
enumeration raises, and the script exits non-zero with the reason."""
import json
import sys

from komle.bindings.v1411.write import witsml

with open(sys.argv[1], "rb") as f:
    doc = witsml.CreateFromDocument(f.read())
traj = doc.trajectory[0]
out = {
    "version": doc.version,
    "nameWell": traj.nameWell,
    "uidWell": traj.uidWell,
    "aziRef": str(traj.aziRef),
    "stations": [],
}
for st in traj.trajectoryStation:
    out["stations"].append({
        "uid": st.uid,
        "type": str(st.typeTrajStation),
        "md": [float(st.md.value()), st.md.uom],
        "tvd": [float(st.tvd.value()), st.tvd.uom],
        "incl": [float(st.incl.value()), st.incl.uom],
        "azi": [float(st.azi.value()), st.azi.uom],
        "dispNs": [float(st.dispNs.value()), st.dispNs.uom],
        "dispEw": [float(st.dispEw.value()), st.dispEw.uom],
        "vertSect": [float(st.vertSect.value()), st.vertSect.uom],
        "dls": [float(st.dls.value()), st.dls.uom],
        "dTimStn": None if st.dTimStn is None else st.dTimStn.isoformat(),
        "location": [
            {
                "crs": None if loc.wellCRS is None else loc.wellCRS.uidRef,
                "easting": [float(loc.easting.value()), loc.easting.uom],
                "northing": [float(loc.northing.value()), loc.northing.uom],
                "extensions": {
                    e.name: [float(e.value_.value()), e.value_.uom] for e in loc.extensionNameValue
                },
            }
            for loc in st.location
        ],
    })
out["comments"] = None if traj.commonData is None else traj.commonData.comments
json.dump(out, sys.stdout)
