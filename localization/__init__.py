"""Visual landmark localization of a rover (dissertation chapter 5), its simulator and evaluation.

Depends on numpy and OpenCV only, and on nothing else of the project. Entry points:

- `localization.yard`: `load_yard`, `shipped_yard_names`, `Yard`, `YardError` (yards/*.json).
- `localization.localizer`: `Localizer` (`on_odometry`, `on_image`, `validation`),
  `LocalizerConfig` and `load_config` (tuning in JSON; config/default.json is the default).
- `localization.sim`: `DiffDriveBody`, `CameraRenderer`, `PathFollower` (see its docstring);
  `RenderParams(realistic=True)` renders through a camera the localizer is not told about.
- `python -m localization.evaluate --yard NAME|PATH --path NAME --seed N [--render ideal|realistic]
  [--odom-hz 10|50]`; docs/localization.md explains the filter and its checks.
"""
