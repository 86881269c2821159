"""The planar SCARA arm with an n-finger gripper: one implementation of :class:`~grasp_ik_ros.core.robot.Robot`.

Build it with ``RobotModel.from_urdf()``; the core reaches everything else through
``RobotModel.partial_ik(friction)``. The modules, one concern each:

* :mod:`~.urdf` -- reading the URDF: links and joints, checked to lie in the x-y plane.
* :mod:`~.model` -- the robot description (:class:`~.model.RobotModel`: joints, fingers, joint
  layout, arm and palm numbers), forward kinematics, the arm's two-link IK, the robot interface.
* :mod:`~.partial_ik` -- the partial IK for the tree: :class:`~.partial_ik.PlanarHandIK` per
  robot and friction, :class:`~.partial_ik.ContactIK` per contact set (assembled from the
  modules below).
* :mod:`~.closed_form` -- the per-robot constants and the closed-form evaluation of the spread
  branches (palm poses, joint vectors, constraint margins), batched with numpy.
* :mod:`~.compiled` -- the scan of a three-finger hand compiled with numba: the batched
  evaluation (collisions included), the transitions, the friction pre-check; bit for bit the
  numpy path's here, which stays the fallback (``GRASP_IK_NUMPY_SCAN=1``).
* :mod:`~.compiled_refine` -- the compiled edge refinement, its probes the plain-float path's.
* :mod:`~.single_point` -- the same closed form at one abduction in plain floats (refinement
  and tree restrictions), cached.
* :mod:`~.branch_scan` -- branch families, scans, adaptive refinement, edge refinement and the
  narrow-window search.
* :mod:`~.extra_fingers` -- hands with more than three fingers: roots of the extra fingers'
  residuals.
* :mod:`~.parallel` -- parallel finger lines: the sliding families.
* :mod:`~.feasibility` -- the friction pre-check and collisions of finger bodies and the palm
  plate with the contour.
* :mod:`~.assignment` -- :class:`~.assignment.PlanarAssignmentIK`: joint domains given a
  prefix, restriction of the branches, solutions.
* :mod:`~.diagnosis` -- why a contact set has no grasp.
* :mod:`~.jacobian` -- the analytic Jacobian of the fingertips (the DLS baselines use it).
* :mod:`~.roots` -- one-dimensional numerics (Brent minimum, regula falsi).
* :mod:`~.short_axis` -- reductions over a short last axis (the fingers) as column operations,
  bit for bit numpy's.
"""
