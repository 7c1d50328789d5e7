"""Watching runs: replay of a run file's poses, offscreen video with overlay and plots (MuJoCo renderer, OpenCV,
H.264), the closed loop's example video (:mod:`.loop_video`), and the meshcat browser viewer. Heavy optional
imports (OpenCV, meshcat) happen only here.

May import: the top-level ``qbot_lab`` modules, :mod:`qbot_lab.sim` (the scene), :mod:`qbot_lab.loop`,
:mod:`qbot_lab.diagnosis` (a model's residual norms beside the video) and :mod:`qbot_lab.study` through the
package's own exports, never its modules."""
