"""Classical completion of a centre (tele-FOV) disparity estimate to the full wide FOV.

A stereo estimate exists only inside the tele FOV (and has holes there). These functions fill every pixel
that has no centre estimate from the wide image and the centre estimate alone -- no trained model:

* :func:`row_fill` -- the baseline: the nearest valid centre value in the same row.
* :func:`background_planes` -- robust planes fitted per horizontal band to the farthest ``quantile`` of the
  centre disparities (the background) and extended outward, with a separate ground plane for the rows
  below the tele FOV (a street's road, a room's floor); the surround far from the centre is mostly
  background. The defaults were chosen on the real train split (KITTI 2012 streets and Middlebury rooms,
  ``python -m app tune real``, docs/tuning.md); on it the best ``quantile`` is 1.0, the band's dominant
  plane.
* :func:`geodesic_fill` -- the nearest centre value along image paths that are expensive across colour
  edges, so objects cut by the tele border continue outward until their edge; beyond a geodesic distance
  cut-off the background planes are used.
* :func:`fgs_fill` -- confidence-weighted Fast Global Smoother propagation (``FGS(d*c) / FGS(c)``).
* :func:`segment_planes` -- outside a street, the regions of the wide image that the FOV measures continue
  as their own planes over the method's fill, so the surround follows the picture instead of a ramp.
* :func:`complete_surround` -- one of the above, chosen by a frozen :class:`CompletionConfig`: the entry
  point the pipeline calls.

All maps are float32 (H, W) disparities in wide pixels with NaN for "no estimate"; confidences are float32
(H, W) in [0, 1].

One idea per module, imports running down this list:

* ``segments`` -- the wide image's regions and their planes (:class:`SegmentConfig`);
* ``config`` -- the settings (:class:`CompletionConfig` and its parts) and :func:`completion_from_record`;
* ``maps`` -- the input checks and how a fill is merged with the centre and a fallback;
* ``rows`` -- the row fill; ``holes`` -- closing the holes inside the tele FOV (:func:`fill_centre_holes`);
* ``plane_fit`` -- the robust plane fit; ``ground`` -- the ground plane below the tele FOV;
* ``street`` -- street scenes and their sides (:func:`street_sides`, :func:`street_scene`);
  ``hidden_strip`` -- the street sides inside the FOV, where the tele does not see (:func:`street_strip`);
* ``band_planes`` -- the background planes per band;
* ``geodesic`` and ``fgs`` -- the edge-aware fills;
* ``complete`` -- :func:`complete_surround` and :func:`close_centre_holes`, which the pipeline shares.
"""

from app.fusion.completion.band_planes import background_planes
from app.fusion.completion.complete import close_centre_holes, complete_surround
from app.fusion.completion.config import (
    CENTRE_HOLES,
    METHODS,
    STREET_ADDED,
    CompletionConfig,
    FgsFillConfig,
    GeodesicConfig,
    PlaneConfig,
    StreetConfig,
    completion_from_record,
)
from app.fusion.completion.fgs import fgs_fill
from app.fusion.completion.geodesic import geodesic_fill, geodesic_nearest
from app.fusion.completion.ground import ground_plane
from app.fusion.completion.hidden_strip import street_strip
from app.fusion.completion.holes import close_by_column, fill_centre_holes
from app.fusion.completion.plane_fit import fit_plane_robust
from app.fusion.completion.rows import row_fill
from app.fusion.completion.segments import SegmentConfig, segment_planes
from app.fusion.completion.street import is_street, street_parts, street_scene, street_sides

__all__ = ["CENTRE_HOLES", "METHODS", "STREET_ADDED", "CompletionConfig", "FgsFillConfig", "GeodesicConfig",
           "PlaneConfig", "SegmentConfig", "StreetConfig", "background_planes", "close_by_column",
           "close_centre_holes", "complete_surround", "completion_from_record", "fgs_fill", "fill_centre_holes",
           "fit_plane_robust", "geodesic_fill", "geodesic_nearest", "ground_plane", "is_street", "row_fill",
           "segment_planes", "street_parts", "street_scene", "street_sides", "street_strip"]
