"""The robot model: a frozen JAX pytree of arrays, built and validated once.

(About 570 lines: the model, its validation and its three constructors — any chain, a DH table
standard or modified, and the structural pattern of the links — are one concern.)

Conventions (used throughout jaxkin):

* Standard Denavit–Hartenberg: ``T_{i-1,i} = Rz(θ_i + θ_off_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)``.
  Frame 0 is the robot base, frame 6 the flange; the tool frame is ``T_flange_tool`` after
  the flange. Lengths in metres, angles in radians, masses in kg, torques in N·m.
* Link ``i`` (1..6) moves with joint ``i``; its centre of mass and inertia are expressed in
  DH frame ``i``. Inertias are about the centre of mass, in kg·m².
* The robot never carries its placement: the base pose is a separate argument
  ``T_world_base`` of every kinematic function, so placement gradients have an obvious target.

The only static (non-traced) field is ``name``; every number is a leaf, so a ``Robot`` can be
passed through ``jit``, differentiated (e.g. with respect to DH lengths) and cast between
float32 and float64 with :meth:`Robot.astype`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

N_JOINTS = 6  # joints of a DH table in the UR family (and of the UR presets)
MAX_JOINTS = 16

#: the floating dtypes jaxkin computes in (float16/bfloat16 are too coarse for its closed forms
#: and unsupported by the linear algebra it uses)
FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))

JOINT_TYPES = ("revolute", "prismatic")


def check_float_dtype(dtype, what: str) -> np.dtype:
    """``dtype`` as a NumPy dtype if it is float32 or float64; else a ``ValueError`` naming
    ``what`` and the dtype."""
    try:
        dt = np.dtype(dtype)
    except TypeError as err:
        raise ValueError(f"{what} must be float32 or float64, got {dtype!r}") from err
    if dt not in FLOAT_DTYPES:
        raise ValueError(f"{what} must be float32 or float64, got {dt}")
    return dt


def _field_shapes(n: int) -> dict[str, tuple[int, ...]]:
    """Field name -> expected shape for an ``n``-joint chain."""
    return {
        "T_links": (n + 1, 4, 4),
        "q_min": (n,),
        "q_max": (n,),
        "qd_max": (n,),
        "tau_max": (n,),
        "link_mass": (n,),
        "link_com": (n, 3),
        "link_inertia": (n, 3, 3),
        "T_flange_tool": (4, 4),
        "payload_mass": (),
        "payload_com": (3,),
    }


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DH:
    """A standard Denavit–Hartenberg table, ``(n,)`` each: ``d``, ``a`` [m], ``alpha``,
    ``theta_offset`` [rad]; ``T_{i-1,i} = Rz(θ_i + θ_off_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)``."""

    d: jax.Array
    a: jax.Array
    alpha: jax.Array
    theta_offset: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Robot:
    """A serial arm with ``n`` actuated joints (1..16), revolute or prismatic.

    Build one with :func:`make_chain` (any chain), :func:`make_robot` (a DH table),
    :func:`jaxkin.urdf.load_urdf` or a preset such as :func:`ur5e`; all of them validate.
    Array fields are leaves of the pytree; ``name``, ``family``, ``joint_types`` and
    ``joint_names`` are static metadata.

    **Geometry.** Every joint moves about (revolute, ``q`` in rad) or along (prismatic, ``q``
    in m) the z-axis of its own frame. With ``M_i(q) = Rz(q)`` or ``Tz(q)``, the frames in the
    robot base are ``frame_0 = T_links[0]`` and ``frame_i = frame_{i-1}·M_i(q_i)·T_links[i]``:
    ``frame_{i-1}`` carries joint ``i`` (z = its axis, origin on it) and ``frame_n`` is the
    flange; the tool is ``frame_n·T_flange_tool``. For a standard-DH arm ``T_links[0] = I``
    and ``T_links[i] = Rz(θ_off_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)``, so ``frame_i`` is DH frame
    ``i``; the table itself is kept in :attr:`dh` for the UR family's closed forms.

    Attributes:
        T_links: ``(n+1, 4, 4)`` fixed rigid transforms of the chain (see above) [m].
        q_min, q_max: ``(n,)`` joint position limits [rad or m].
        qd_max: ``(n,)`` joint speed limits [rad/s or m/s].
        tau_max: ``(n,)`` joint torque (force) limits [N·m or N].
        link_mass: ``(n,)`` link masses [kg]; link ``i`` moves with joint ``i`` and no later one.
        link_com: ``(n, 3)`` centre of mass of link i in ``frame_i`` [m].
        link_inertia: ``(n, 3, 3)`` inertia of link i about its centre of mass,
            ``frame_i`` axes [kg·m²].
        T_flange_tool: ``(4, 4)`` tool frame in the flange frame.
        payload_mass: ``()`` payload mass [kg], rigidly attached to the tool.
        payload_com: ``(3,)`` payload centre of mass in the tool frame [m].
        dh: the standard-DH table when the robot was built from one (:class:`DH`), else None.
        name: static label.
        family: static; ``"ur"`` declares the Universal Robots structure (a DH table with
            α = (π/2, 0, 0, π/2, −π/2, 0), a1 = a4 = a5 = a6 = 0, d2 = d3 = 0, and a2, a3, d6
            nonzero — the closed forms divide by them; any signs), checked on build, which
            enables the UR fast paths (closed-form IK, det J, singularity factors);
            ``"generic"`` otherwise.
        joint_types: static, ``n`` entries ``"revolute"`` or ``"prismatic"``.
        joint_names: static, ``n`` names.
        link_structure: static; per link the ``3×4`` entries of ``T_links[i]`` (rotation and
            translation) that are structurally ``0``, ``1`` or ``−1`` — a URDF's right-angle
            ``rpy`` and axis-aligned offsets — as those numbers, ``None`` for the others; or
            ``None`` (nothing folded). :func:`make_chain` finds them on build (within 1e-12,
            snapping the stored values to them); the general-chain fast path folds them at
            trace time, so no arithmetic is spent on them and no derivative flows to them
            (:func:`jaxkin.kinematics.fk_reference` always uses the full arrays).
    """

    T_links: jax.Array
    q_min: jax.Array
    q_max: jax.Array
    qd_max: jax.Array
    tau_max: jax.Array
    link_mass: jax.Array
    link_com: jax.Array
    link_inertia: jax.Array
    T_flange_tool: jax.Array
    payload_mass: jax.Array
    payload_com: jax.Array
    dh: DH | None = None
    name: str = dataclasses.field(default="robot", metadata=dict(static=True))
    family: str = dataclasses.field(default="generic", metadata=dict(static=True))
    joint_types: tuple[str, ...] = dataclasses.field(
        default=("revolute",) * N_JOINTS, metadata=dict(static=True)
    )
    joint_names: tuple[str, ...] = dataclasses.field(default=(), metadata=dict(static=True))
    link_structure: tuple | None = dataclasses.field(default=None, metadata=dict(static=True))

    @property
    def n_joints(self) -> int:
        """Number of actuated joints ``n``."""
        return len(self.joint_types)

    @property
    def dtype(self) -> jnp.dtype:
        """Floating dtype of the model's arrays."""
        return self.T_links.dtype

    def _dh_field(self, field: str) -> jax.Array:
        if self.dh is None:
            raise ValueError(
                f"robot {self.name!r} has no DH table (built from a URDF or a general chain); "
                f"Robot.{field} exists only for robots built with make_robot"
            )
        return getattr(self.dh, field)

    @property
    def d(self) -> jax.Array:
        """``(n,)`` DH offsets along z [m] (DH-built robots only)."""
        return self._dh_field("d")

    @property
    def a(self) -> jax.Array:
        """``(n,)`` DH link lengths along x [m] (DH-built robots only)."""
        return self._dh_field("a")

    @property
    def alpha(self) -> jax.Array:
        """``(n,)`` DH link twists [rad] (DH-built robots only)."""
        return self._dh_field("alpha")

    @property
    def theta_offset(self) -> jax.Array:
        """``(n,)`` DH joint-angle offsets [rad] (DH-built robots only)."""
        return self._dh_field("theta_offset")

    @property
    def revolute(self) -> np.ndarray:
        """``(n,)`` static bool mask: True for revolute joints."""
        return np.array([t == "revolute" for t in self.joint_types], bool)

    def astype(self, dtype) -> Robot:
        """Return a copy whose arrays are cast to ``dtype`` (float32 or float64)."""
        dtype = check_float_dtype(dtype, "Robot.astype dtype")
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), self)

    def replace(self, **changes) -> Robot:
        """Return a validated copy with some fields replaced (see :func:`make_robot` for a
        DH-built robot — whose ``T_links`` follow its table — and :func:`make_chain` else)."""
        keep = ("q_min", "q_max", "qd_max", "tau_max", "link_mass", "link_com", "link_inertia")
        keep += ("T_flange_tool", "payload_mass", "payload_com")
        fields = {k: getattr(self, k) for k in keep}
        fields.update(name=self.name, dtype=self.dtype)
        if self.dh is not None:
            fields.update({f.name: getattr(self.dh, f.name) for f in dataclasses.fields(DH)})
            fields["family"] = self.family
            fields.update(changes)
            return make_robot(**fields)
        fields.update(
            T_links=self.T_links, joint_types=self.joint_types, joint_names=self.joint_names
        )
        fields.update(changes)
        return make_chain(**fields)


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _check_rigid_np(T: np.ndarray, what: str) -> None:
    R = T[..., :3, :3]
    eye = np.broadcast_to(np.eye(3), R.shape)
    ok = np.allclose(np.swapaxes(R, -1, -2) @ R, eye, atol=1e-6) and np.allclose(
        T[..., 3, :], [0, 0, 0, 1]
    )
    if not ok:
        raise ValueError(f"{what} must be a rigid transform (orthonormal R, last row 0 0 0 1)")
    if np.any(np.abs(np.linalg.det(R) - 1.0) > 1e-6):
        raise ValueError(f"{what} rotation must have determinant +1")


def validate_robot(robot: Robot) -> Robot:
    """Check shapes, dtypes and values of every field; raise ``ValueError`` naming the field.

    Shape checks always run; value checks (finite, positive limits, ``q_min < q_max``,
    symmetric positive semi-definite inertias, rigid transforms) run only on concrete
    (non-traced) arrays. Returns ``robot`` unchanged so it can be used inline.
    """
    if not isinstance(robot, Robot):
        raise ValueError(f"expected a jaxkin Robot, got {type(robot).__name__}")
    types = robot.joint_types
    if not isinstance(types, tuple) or not 1 <= len(types) <= MAX_JOINTS:
        raise ValueError(f"Robot.joint_types must be a tuple of 1..{MAX_JOINTS} joint types")
    bad = [t for t in types if t not in JOINT_TYPES]
    if bad:
        raise ValueError(f"Robot.joint_types entries must be one of {JOINT_TYPES}, got {bad[0]!r}")
    n = len(types)
    if robot.joint_names and len(robot.joint_names) != n:
        raise ValueError(f"Robot.joint_names must have {n} entries, got {len(robot.joint_names)}")
    shapes = _field_shapes(n)
    if robot.dh is not None:
        shapes.update({f"dh.{f.name}": (n,) for f in dataclasses.fields(DH)})
    leaves = {}
    for name, shape in shapes.items():
        x = getattr(robot.dh, name[3:]) if name.startswith("dh.") else getattr(robot, name)
        if not hasattr(x, "shape") or tuple(x.shape) != shape:
            got = tuple(x.shape) if hasattr(x, "shape") else type(x).__name__
            hint = " (a batched Robot? vmap over it instead)" if hasattr(x, "shape") else ""
            raise ValueError(f"Robot.{name} must have shape {shape}, got {got}{hint}")
        check_float_dtype(x.dtype, f"Robot.{name}")
        leaves[name] = x
    if not all(_is_concrete(x) for x in leaves.values()):
        return robot
    values = {k: np.asarray(x, dtype=np.float64) for k, x in leaves.items()}
    for name, x in values.items():
        if not np.all(np.isfinite(x)):
            raise ValueError(f"Robot.{name} must be finite, got {x.tolist()}")
    if not np.all(values["q_min"] < values["q_max"]):
        raise ValueError(
            f"Robot.q_min must be < Robot.q_max per joint, got {values['q_min'].tolist()} "
            f"and {values['q_max'].tolist()}"
        )
    for name in ("qd_max", "tau_max"):
        if not np.all(values[name] > 0):
            raise ValueError(f"Robot.{name} must be positive, got {values[name].tolist()}")
    for name in ("link_mass", "payload_mass"):
        if not np.all(values[name] >= 0):
            raise ValueError(f"Robot.{name} must be non-negative, got {values[name].tolist()}")
    inertia = values["link_inertia"]
    if not np.allclose(inertia, np.swapaxes(inertia, -1, -2), atol=1e-9):
        raise ValueError("Robot.link_inertia must be symmetric")
    if np.min(np.linalg.eigvalsh(inertia)) < -1e-9:
        raise ValueError("Robot.link_inertia must be positive semi-definite")
    _check_rigid_np(values["T_flange_tool"], "Robot.T_flange_tool")
    _check_rigid_np(values["T_links"], "Robot.T_links")
    if robot.family not in ("ur", "generic"):
        raise ValueError(f"Robot.family must be 'ur' or 'generic', got {robot.family!r}")
    if robot.family == "ur":
        if robot.dh is None or n != N_JOINTS or not all(t == "revolute" for t in types):
            raise ValueError(
                "Robot.family='ur' needs a six-joint revolute DH table (build it with make_robot)"
            )
        d, a, alpha = values["dh.d"], values["dh.a"], values["dh.alpha"]
        ok = (
            np.allclose(alpha, _UR_ALPHA, atol=1e-9)
            and np.allclose(a[[0, 3, 4, 5]], 0.0, atol=1e-12)
            and np.allclose(d[[1, 2]], 0.0, atol=1e-12)
        )
        if not ok:
            raise ValueError(
                "Robot.family='ur' needs α = (π/2, 0, 0, π/2, −π/2, 0), a1 = a4 = a5 = a6 = 0 and "
                f"d2 = d3 = 0; got alpha={alpha.tolist()}, a={a.tolist()}, "
                f"d={d.tolist()} (use family='generic')"
            )
        # the closed forms divide by a2·a3 (elbow) and by d6 (wrist angle θ5)
        for field, arr, i, label in (("a", a, 1, "a2"), ("a", a, 2, "a3"), ("d", d, 5, "d6")):
            v = float(arr[i])
            if abs(v) < _UR_MIN_LENGTH:
                raise ValueError(
                    f"Robot.family='ur' needs {label} = Robot.{field}[{i}] nonzero "
                    f"(|{label}| ≥ {_UR_MIN_LENGTH:g} m: the closed-form IK divides by it), "
                    f"got {v!r} (use family='generic')"
                )
    return robot


def _as_array(key: str, value, dtype) -> jax.Array:
    if isinstance(value, jax.core.Tracer):
        return value.astype(dtype)
    arr = np.asarray(value)
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
    ):
        raise ValueError(f"Robot.{key} must be numeric, got {arr.dtype}")
    return jnp.asarray(arr, dtype=dtype)


def _default_dtype(dtype) -> np.dtype:
    return check_float_dtype(jnp.zeros(()).dtype if dtype is None else dtype, "dtype")


def _n_from(name: str, x) -> int:
    shape = tuple(x.shape) if hasattr(x, "shape") else np.shape(x)
    if len(shape) != 1 or not 1 <= shape[0] <= MAX_JOINTS:
        raise ValueError(f"{name} must have shape (n,) with 1 ≤ n ≤ {MAX_JOINTS}, got {shape}")
    return int(shape[0])


def make_chain(
    T_links,
    joint_types,
    q_min,
    q_max,
    qd_max,
    tau_max,
    link_mass=None,
    link_com=None,
    link_inertia=None,
    *,
    T_flange_tool=None,
    payload_mass=0.0,
    payload_com=None,
    joint_names=None,
    name: str = "robot",
    fold_structure: bool = True,
    dtype=None,
) -> Robot:
    """Build and validate a :class:`Robot` for any serial chain (see the class for the model).

    Args:
        T_links: ``(n+1, 4, 4)`` rigid transforms of the chain.
        joint_types: ``n`` strings, ``"revolute"`` or ``"prismatic"``.
        q_min, q_max, qd_max, tau_max: ``(n,)`` limits [rad or m, rad/s or m/s, N·m or N].
        link_mass, link_com, link_inertia: ``(n,)`` [kg], ``(n, 3)`` [m], ``(n, 3, 3)``
            [kg·m²] inertials in ``frame_i``; default massless links.
        T_flange_tool: ``(4, 4)`` tool in the flange frame (default identity).
        payload_mass, payload_com: payload [kg] and its centre of mass in the tool frame [m].
        joint_names: ``n`` names (default ``joint1`` …).
        name: label.
        fold_structure: find the structural entries of ``T_links`` (see
            :attr:`Robot.link_structure`); False keeps every entry a differentiable leaf.
        dtype: float32 or float64 (default JAX's default float dtype).
    Raises:
        ValueError: naming the field, for a wrong shape, a non-finite value, a non-rigid
            transform, ``q_min ≥ q_max``, non-positive speed/torque limits, …
    """
    dtype = _default_dtype(dtype)
    joint_types = tuple(str(t) for t in joint_types)
    n = len(joint_types)
    if not 1 <= n <= MAX_JOINTS:
        raise ValueError(f"joint_types must name 1..{MAX_JOINTS} joints, got {n}")
    names = tuple(f"joint{i + 1}" for i in range(n)) if joint_names is None else joint_names
    fields = dict(
        T_links=T_links,
        q_min=q_min,
        q_max=q_max,
        qd_max=qd_max,
        tau_max=tau_max,
        link_mass=np.zeros(n) if link_mass is None else link_mass,
        link_com=np.zeros((n, 3)) if link_com is None else link_com,
        link_inertia=np.zeros((n, 3, 3)) if link_inertia is None else link_inertia,
        T_flange_tool=np.eye(4) if T_flange_tool is None else T_flange_tool,
        payload_mass=payload_mass,
        payload_com=np.zeros(3) if payload_com is None else payload_com,
    )
    arrays = {k: _as_array(k, v, dtype) for k, v in fields.items()}
    structure = None
    if fold_structure and _is_concrete(arrays["T_links"]):
        arrays["T_links"], structure = _link_structure(arrays["T_links"])
    robot = Robot(
        **arrays,
        name=name,
        joint_types=joint_types,
        joint_names=tuple(str(s) for s in names),
        link_structure=structure,
    )
    return validate_robot(robot)


_STRUCTURAL = (0.0, 1.0, -1.0)


def _link_structure(T_links: jax.Array) -> tuple[jax.Array, tuple | None]:
    """``T_links`` with entries within 1e-12 of 0, ±1 snapped to them, and the static pattern
    of :attr:`Robot.link_structure` (``None`` when no entry is structural)."""
    L = np.array(T_links, dtype=np.float64)
    if L.ndim != 3 or L.shape[1:] != (4, 4):
        return T_links, None  # validate_robot names the shape
    pattern = []
    for i in range(L.shape[0]):
        rows = []
        for r in range(3):
            row = []
            for k in range(4):
                v = next((c for c in _STRUCTURAL if abs(L[i, r, k] - c) <= 1e-12), None)
                if v is not None:
                    L[i, r, k] = v
                row.append(v)
            rows.append(tuple(row))
        pattern.append(tuple(rows))
    if all(v is None for link in pattern for row in link for v in row):
        return T_links, None
    return jnp.asarray(L, T_links.dtype), tuple(pattern)


def dh_links(d, a, alpha, theta_offset, *, modified: bool = False) -> jax.Array:
    """``T_links (n+1, 4, 4)`` of a DH table (revolute joints; see :class:`Robot`).

    Standard: ``T_links[0] = I``, ``T_links[i] = Rz(θ_off_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)``.
    Modified (Craig): ``T_{i-1,i} = Rx(α_{i-1})·Tx(a_{i-1})·Rz(θ_i + θ_off_i)·Tz(d_i)``, so
    ``T_links[0] = Rx(α_0)·Tx(a_0)·Rz(θ_off_1)``,
    ``T_links[i] = Tz(d_i)·Rx(α_i)·Tx(a_i)·Rz(θ_off_{i+1})`` and ``T_links[n] = Tz(d_n)``
    (``α_n``, ``a_n`` of a modified table are not used). Inputs ``(n,)`` [m, rad].
    """
    d, a, alpha, off = (jnp.asarray(x) for x in (d, a, alpha, theta_offset))
    zero, one = jnp.zeros_like(d), jnp.ones_like(d)

    def mat(rows):
        return jnp.stack([jnp.stack(r, -1) for r in rows], -2)

    co, so, ca, sa = jnp.cos(off), jnp.sin(off), jnp.cos(alpha), jnp.sin(alpha)
    bottom = [zero, zero, zero, one]
    if not modified:
        T = mat(
            [
                [co, -so * ca, so * sa, a * co],
                [so, co * ca, -co * sa, a * so],
                [zero, sa, ca, d],
                bottom,
            ]
        )
        return jnp.concatenate([jnp.eye(4, dtype=T.dtype)[None], T], 0)
    # Rx(α)·Tx(a)·Rz(θ_off) for the step into each joint, then Tz(d) out of it
    pre = mat(
        [
            [co, -so, zero, a],
            [ca * so, ca * co, -sa, zero],
            [sa * so, sa * co, ca, zero],
            bottom,
        ]
    )
    Tz = mat([[one, zero, zero, zero], [zero, one, zero, zero], [zero, zero, one, d], bottom])
    mid = Tz[:-1] @ pre[1:]
    return jnp.concatenate([pre[:1], mid, Tz[-1:]], 0)


def make_robot(
    *,
    d,
    a,
    alpha,
    q_min,
    q_max,
    qd_max,
    tau_max,
    link_mass,
    link_com,
    link_inertia=None,
    theta_offset=None,
    T_flange_tool=None,
    payload_mass=0.0,
    payload_com=None,
    name: str = "robot",
    family: str = "generic",
    modified: bool = False,
    joint_names=None,
    dtype=None,
) -> Robot:
    """Build and validate a :class:`Robot` (revolute joints) from a Denavit–Hartenberg table.

    Args:
        d, a, alpha, theta_offset: ``(n,)`` DH parameters [m, m, rad, rad] (``theta_offset``
            default zeros).
        q_min, q_max, qd_max, tau_max: ``(n,)`` limits [rad, rad/s, N·m].
        link_mass, link_com, link_inertia: ``(n,)`` [kg], ``(n, 3)`` [m], ``(n, 3, 3)``
            [kg·m²] (default zeros: point masses), in DH frame ``i`` of the table's convention.
        T_flange_tool, payload_mass, payload_com: as for :func:`make_chain`.
        name: label. family: ``"ur"`` for the UR structure (see :class:`Robot`).
        modified: ``False`` standard DH (the table is kept in ``robot.dh``: the UR fast paths
            read it), ``True`` modified (Craig) DH, turned into a general chain (no ``dh``).
        joint_names: ``n`` names (default ``joint1`` …). dtype: float32/float64.
    """
    dtype = _default_dtype(dtype)
    n = _n_from("d", d)
    dh_in = dict(
        d=d, a=a, alpha=alpha, theta_offset=np.zeros(n) if theta_offset is None else theta_offset
    )
    dh = DH(**{k: _as_array(f"dh.{k}", v, dtype) for k, v in dh_in.items()})
    shapes = {k: tuple(getattr(dh, k).shape) for k in ("d", "a", "alpha", "theta_offset")}
    if any(shape != (n,) for shape in shapes.values()):
        got = ", ".join(f"{k} {v}" for k, v in shapes.items())
        raise ValueError(f"the DH table must have one entry per joint (shape (n,)), got {got}")
    for k in shapes:
        x = getattr(dh, k)
        if _is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
            raise ValueError(f"Robot.dh.{k} must be finite, got {np.asarray(x).tolist()}")
    links = dh_links(dh.d, dh.a, dh.alpha, dh.theta_offset, modified=modified)
    inertia = np.zeros((n, 3, 3)) if link_inertia is None else link_inertia
    com, inertia = link_com, inertia
    if modified:  # inertials given in the modified-DH frame i = frame_i · P_i⁻¹
        if family != "generic":
            raise ValueError("a modified-DH table builds a general chain: use family='generic'")
        com, inertia = _modified_dh_inertials(
            links,
            dh,
            _as_array("link_com", link_com, dtype),
            _as_array("link_inertia", inertia, dtype),
        )
    robot = make_chain(
        links,
        ("revolute",) * n,
        q_min,
        q_max,
        qd_max,
        tau_max,
        link_mass,
        com,
        inertia,
        T_flange_tool=T_flange_tool,
        payload_mass=payload_mass,
        payload_com=payload_com,
        joint_names=joint_names,
        name=name,
        dtype=dtype,
    )
    if modified:
        return robot
    return validate_robot(dataclasses.replace(robot, dh=dh, family=family))


def _modified_dh_inertials(links, dh: DH, com, inertia):
    """Link inertials from modified-DH frames into ``frame_i`` (``frame_i = MDH_i·P_i`` with
    ``P_i = Rx(α_i)·Tx(a_i)·Rz(θ_off_{i+1})``, ``P_n = I``)."""
    # P_i = Tz(d_i)⁻¹ · T_links[i]
    P = links[1:].at[:, 2, 3].add(-dh.d)
    Pinv_R = jnp.swapaxes(P[:, :3, :3], -1, -2)
    Pinv_p = -jnp.einsum("nij,nj->ni", Pinv_R, P[:, :3, 3])
    com_f = jnp.einsum("nij,nj->ni", Pinv_R, com) + Pinv_p
    inertia_f = Pinv_R @ inertia @ jnp.swapaxes(Pinv_R, -1, -2)
    return com_f, inertia_f


# the UR family's structure (checked by validate_robot)
_UR_MIN_LENGTH = 1e-6  # [m]
_HALF_PI = math.pi / 2
_UR_ALPHA = (_HALF_PI, 0.0, 0.0, _HALF_PI, -_HALF_PI, 0.0)
