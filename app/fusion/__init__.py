"""Classical fusion blocks: the SGBM stereo source (T convention), decision selection, FGS seam smoothing,
sparse sampling for RGBD-SHG-SIDENet and the classical surround completion. ``tune`` (not imported here)
holds the parameter search on synthetic validation data."""

from app.fusion.classical_stereo import SgbmConfig, classical_stereo
from app.fusion.decision import Source, decision_select
from app.fusion.seam import SeamConfig, smooth_seam
from app.fusion.sparse import SparseConfig, sample_sparse, sample_sparse_random
from app.fusion.completion import (
                                 CompletionConfig,
                                 FgsFillConfig,
                                 GeodesicConfig,
                                 PlaneConfig,
                                 background_planes,
                                 complete_surround,
                                 fgs_fill,
                                 geodesic_fill,
                                 row_fill,
)

__all__ = ["CompletionConfig", "FgsFillConfig", "GeodesicConfig", "PlaneConfig", "SeamConfig", "SgbmConfig",
           "Source", "SparseConfig", "background_planes", "classical_stereo", "complete_surround",
           "decision_select", "fgs_fill", "geodesic_fill", "row_fill", "sample_sparse", "sample_sparse_random",
           "smooth_seam"]
