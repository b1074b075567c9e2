"""The long-range (visual) terrain classifier (thesis ch. 6, §7.10): U-SURF descriptors and the
fast-Hessian detector, bag of words, the pinhole camera and its calibration, augmented training
views, the homogeneous classifier (with a reject option for unknown terrain) and mixed-terrain
segmentation with boundary refinement. Uses
`classify` (its SVM)."""
from iartec_jax.vision import (bow, calibrate, camera, hessian, model, refine, segment, surf, terrain, texture, train,
                               unknown, views)
from iartec_jax.vision.calibrate import CalibrationError, load_calibration
from iartec_jax.vision.camera import Camera, intrinsics, look_from, project, to_ground
from iartec_jax.vision.terrain import VisualModel, VisualSpec
from iartec_jax.vision.train import TrainInfo, fit_photos
from iartec_jax.vision.views import ImageError, Photo, load_folder, read_image

__all__ = [n for n in dir() if not n.startswith("_")]
