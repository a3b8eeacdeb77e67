"""ctypes mirror of the native coupled step (``ski_fmu/csrc/ski_engine.h``) and the
:class:`NativeStepper` that drives it for the engine.

The step is C in the same shared library as the contact kernel (``_ckernel.lib``). It calls
MuJoCo through function pointers taken here from MuJoCo's own shared library (the one the
``mujoco`` Python package loaded: ``ctypes.CDLL`` of the same file returns the same loaded
library, so the ``mjModel``/``mjData`` of the bindings are used directly), and reads and writes
the mjData arrays through the numpy views of the bindings. Nothing is compiled against MuJoCo.
"""
from __future__ import annotations

import ctypes
import sys
from pathlib import Path

import numpy as np

from . import _ckernel as ck

EXPLICIT, IMPLICIT = 0, 1                        # SKE_EXPLICIT, SKE_IMPLICIT
JAC_TANGENT, JAC_DIFFERENCES = 0, 1              # SKE_JAC_*
POSE_MODES = ("none", "diagonal", "full")      # SKE_POSE_*
ERR_SINGULAR, ERR_NAN, ERR_DEPTH = 100, 101, 102  # SKE_ERR_*

_P = ctypes.c_void_p
_I = ctypes.c_int
_D = ctypes.c_double


def _ancestors(m, dof: int) -> set:
    out = set()
    while dof >= 0:
        out.add(int(dof))
        dof = int(m.dof_parentid[dof])
    return out


def tendon_matrices(m, ptr):
    """(K, C) pointers: the fixed tendons' sum k a a^T and c a a^T (nv x nv), or (None, None).
    The implicit step eliminates the tree's matrix without fill-in (tree_solve), which holds
    only if every tendon couples DOFs of one chain (each an ancestor of the others): checked."""
    import mujoco
    if m.ntendon == 0:
        return None, None
    K, C = np.zeros((m.nv, m.nv)), np.zeros((m.nv, m.nv))
    for t in range(m.ntendon):
        a = np.zeros(m.nv)
        for w in range(m.tendon_adr[t], m.tendon_adr[t] + m.tendon_num[t]):
            if m.wrap_type[w] != mujoco.mjtWrap.mjWRAP_JOINT:      # a fixed tendon's joint
                raise ValueError(f"tendon {t}: the native step takes fixed tendons only")
            a[m.jnt_dofadr[m.wrap_objid[w]]] += m.wrap_prm[w]
        dofs = sorted(int(i) for i in np.flatnonzero(a))
        deepest = _ancestors(m, dofs[-1]) if dofs else set()
        if any(i not in deepest for i in dofs):
            raise ValueError(f"tendon {t} couples joints on different chains of the tree: the "
                             "native implicit step cannot take it without fill-in")
        K += float(np.ravel(m.tendon_stiffness[t])[0]) * np.outer(a, a)
        C += float(np.ravel(m.tendon_damping[t])[0]) * np.outer(a, a)
    return ptr(K), ptr(C)


class MujocoFunctions(ctypes.Structure):
    _fields_ = [(n, _P) for n in ("step1", "step2", "jac_body", "jac_body_com", "full_m",
                                  "integrate_pos")]


class Arrays(ctypes.Structure):
    _fields_ = [("m", _P), ("d", _P), ("nv", _I)] + [(n, _P) for n in (
        "qpos", "qvel", "qfrc_passive", "qfrc_bias", "xpos", "xquat", "xipos", "cvel",
        "subtree_com", "xfrc_applied", "dof_damping", "dof_stiffness", "dof_parent", "cdof",
        "tendon_K", "tendon_C")]


class Config(ctypes.Structure):
    _fields_ = [("scheme", _I), ("dt", _D), ("theta", _D), ("pose_jacobian", _I),
                ("pose_every", _I), ("jacobian_method", _I), ("n_segments", _I),
                ("seg_body", _P), ("seg_root", _P), ("mu0", _D), ("k_mu", _D),
                ("ref_segment", _I), ("k_drag", _D), ("drag_body", _I), ("drag_root", _I),
                ("drag_add", _I), ("check_every", _I), ("ref_body", _I),
                ("target_length", _D), ("thickness", _P)]


class Report(ctypes.Structure):
    _fields_ = [("steps", _I), ("reached", _I), ("frac", _D), ("length", _D),
                ("segment", _I), ("value", _D), ("fallbacks", ctypes.c_long),
                ("substeps", ctypes.c_long), ("max_level", _I)]


class Actuation(ctypes.Structure):
    """ske_actuation (ski_engine.h): the servo targets' numbers of an actuated sledge."""
    _fields_ = [("qpos_spring", _P), ("roll_qpos", _I * 2), ("lean_qpos", _I), ("incline_qpos", _I),
                ("edge0_deg", _D), ("lean_share", _D), ("com_lateral", _D), ("incline_ref_deg", _D)]


_lib = ck.lib
_lib.ske_create.restype = _P
_lib.ske_create.argtypes = [_P, _P, _P, _P, ctypes.c_char_p, ctypes.c_size_t]
_lib.ske_set_actions.restype = None
_lib.ske_set_actions.argtypes = [_P, _D, _D]
_lib.ske_free.restype = None
_lib.ske_free.argtypes = [_P]
_lib.ske_step.restype = _I
_lib.ske_step.argtypes = [_P, _P, _I, _I, _P, _P]
_lib.ske_memory_advance.restype = _I
_lib.ske_memory_advance.argtypes = [_P, _P, _P]
_lib.ske_reset_path.restype = None
_lib.ske_reset_path.argtypes = [_P]
_lib.ske_last_contact.restype = ctypes.POINTER(_D)
_lib.ske_last_contact.argtypes = [_P]

_MUJOCO = None


def mujoco_library():
    """MuJoCo's shared library, the one the ``mujoco`` package uses (loaded with RTLD_GLOBAL)."""
    global _MUJOCO
    if _MUJOCO is None:
        import mujoco
        here = Path(mujoco.__file__).resolve().parent
        patterns = {"win32": ("mujoco*.dll",), "darwin": ("libmujoco*.dylib",)}.get(
            sys.platform, ("libmujoco.so*",))
        found = sorted(p for pat in patterns for p in here.glob(pat))
        if not found:
            raise RuntimeError(f"MuJoCo's shared library not found in {here}: the native engine "
                               "needs the mujoco package's library")
        _MUJOCO = ctypes.CDLL(str(found[-1]), mode=getattr(ctypes, "RTLD_GLOBAL", 0))
    return _MUJOCO


def _fn(lib, name: str) -> int:
    return ctypes.cast(getattr(lib, name), _P).value


class NativeStepper:
    """The coupled steps of a :class:`~ski_fmu.sledge.SledgeModel` and a
    :class:`~ski_fmu.contact.ContactModel` in C (see ``ski_engine.h`` for the schemes).

    ``scheme`` "explicit" (the model's MuJoCo integrator, contact explicit: the reference) or
    "implicit"; ``theta``, ``pose_jacobian``, ``pose_every``, ``jacobian`` ("tangent" or
    "differences") tune the implicit step. ``mu0, k_mu`` the speed friction, ``k_drag`` the air
    drag (ski_fmu.engine.EffectHook). ``target_length`` (m, 0: none), ``thickness`` (n_skis, 19)
    and ``check_every`` (steps) the run's checks. Holds the arrays it points at alive."""

    def __init__(self, mbs, contact, *, scheme: str, dt: float, theta: float = 1.0,
                 pose_jacobian: str = "full", pose_every: int = 1, jacobian: str = "tangent",
                 k_mu: float = 0.0, k_drag: float = 0.0, check_every: int = 1,
                 target_length: float = 0.0, thickness=None):
        import mujoco
        if scheme not in ("explicit", "implicit"):
            raise ValueError(f"scheme must be 'explicit' or 'implicit', got {scheme!r}")
        if pose_jacobian not in POSE_MODES:
            raise ValueError(f"pose_jacobian must be one of {', '.join(POSE_MODES)}, got "
                             f"{pose_jacobian!r}")
        if jacobian not in ("tangent", "differences"):
            raise ValueError(f"jacobian must be 'tangent' or 'differences', got {jacobian!r}")
        m, d = mbs.model, mbs.data
        if m.nv != d.qvel.shape[0] or d.nefc != 0 or m.neq != 0:
            raise ValueError("the native step needs a model without constraints")
        self.mbs, self.contact = mbs, contact
        lib = mujoco_library()
        self._mj = MujocoFunctions(_fn(lib, "mj_step1"), _fn(lib, "mj_step2"),
                                   _fn(lib, "mj_jacBody"), _fn(lib, "mj_jacBodyCom"),
                                   _fn(lib, "mj_fullM"), _fn(lib, "mj_integratePos"))
        keep = self._keep = []

        def ptr(x, dtype=np.float64):
            if not (isinstance(x, np.ndarray) and x.dtype == dtype and x.flags.c_contiguous):
                x = np.ascontiguousarray(x, dtype=dtype)
            keep.append(x)
            return x.ctypes.data

        free_dof = m.jnt_type[m.dof_jntid] == mujoco.mjtJoint.mjJNT_FREE
        stiffness = np.where(free_dof, 0.0, m.jnt_stiffness[m.dof_jntid])
        self._arr = Arrays(m._address, d._address, m.nv, ptr(d.qpos), ptr(d.qvel),
                           ptr(d.qfrc_passive), ptr(d.qfrc_bias), ptr(d.xpos), ptr(d.xquat),
                           ptr(d.xipos), ptr(d.cvel), ptr(d.subtree_com), ptr(d.xfrc_applied),
                           ptr(m.dof_damping), ptr(stiffness), ptr(m.dof_parentid, np.int32),
                           ptr(d.cdof), *tendon_matrices(m, ptr))
        body = mbs.seg_body.reshape(-1).astype(np.int32)
        root = m.body_rootid[body].astype(np.int32)
        sb = mbs.sledge_body if hasattr(mbs, "sledge_body") else int(body[0])
        self.n_segments = len(body)
        self._cfg = Config(
            scheme=EXPLICIT if scheme == "explicit" else IMPLICIT, dt=float(dt),
            theta=float(theta), pose_jacobian=POSE_MODES.index(pose_jacobian),
            pose_every=int(pose_every),
            jacobian_method=JAC_TANGENT if jacobian == "tangent" else JAC_DIFFERENCES,
            n_segments=len(body), seg_body=ptr(body, np.int32), seg_root=ptr(root, np.int32),
            mu0=float(contact.snow.mu), k_mu=float(k_mu),
            ref_segment=int(np.flatnonzero(body == mbs.ref_body)[0]) if hasattr(mbs, "ref_body")
            else 0,
            k_drag=float(k_drag), drag_body=int(sb), drag_root=int(m.body_rootid[sb]),
            drag_add=int(bool(np.any(body == sb))), check_every=int(check_every),
            ref_body=int(getattr(mbs, "ref_body", body[0])), target_length=float(target_length),
            thickness=None if thickness is None else ptr(np.asarray(thickness).reshape(-1)))
        msg = ctypes.create_string_buffer(256)
        self._eng = _lib.ske_create(ctypes.addressof(self._mj), ctypes.addressof(self._arr),
                                    ctypes.addressof(self._cfg), contact._mem.ctypes.data, msg,
                                    len(msg))
        if not self._eng:
            raise ValueError(msg.value.decode())
        self._par = ctypes.addressof(contact.c_params)
        self._rep = Report()
        self._err = ck.Error()
        self._rep_p, self._err_p = ctypes.addressof(self._rep), ctypes.addressof(self._err)
        seg = _lib.ske_last_contact(self._eng)
        self.last_contact = np.ctypeslib.as_array(seg, shape=(len(body) // 19, 19, ck.N_SEG_OUT))
        self.implicit = scheme == "implicit"
        self.dt = float(dt)

    def __del__(self):
        eng, self._eng = getattr(self, "_eng", None), None
        if eng:
            _lib.ske_free(eng)

    def reset_path(self) -> None:
        """Start the reference point's path here (length 0)."""
        _lib.ske_reset_path(self._eng)

    def step(self, n: int, check_at_end: bool = False) -> tuple[int, Report]:
        """``n`` steps (fewer if the target length is reached or the run fails): (status,
        report). The implicit scheme's time is advanced here (MuJoCo's mj_step2 does it in the
        explicit one)."""
        st = _lib.ske_step(self._eng, self._par, int(n), int(bool(check_at_end)), self._rep_p,
                           self._err_p)
        done = self._rep.steps
        while st == ck.ERR_MEMORY_FULL:
            # the contact's snow memory needs a larger block: move it (the contact model's
            # parameters then point at the new one), make the advance the step could not,
            # and go on with the remaining steps
            self.contact.grow_memory(int(self._err.value))
            st = _lib.ske_memory_advance(self._eng, self._par, self._err_p)
            if st or self._rep.reached or done >= n:
                break
            st = _lib.ske_step(self._eng, self._par, int(n - done), int(bool(check_at_end)),
                               self._rep_p, self._err_p)
            done += self._rep.steps
        self._rep.steps = done
        if self.implicit:
            d = self.mbs.data
            t = d.time
            for _ in range(self._rep.steps):
                t += self.dt
            d.time = t
        return st, self._rep

    def error_message(self, status: int) -> str:
        if status == ERR_SINGULAR:
            return "the implicit step's matrix lost its positive pivots"
        if status == ERR_NAN:
            return "NaN in the state"
        if status == ERR_DEPTH:
            return "a segment deeper in the snow than the ski is thick"
        return ck.error_message(self._err)


def set_actions(actuation: Actuation, edge_angle_deg: float, lean_m: float) -> None:
    """The servos' targets of an actuated sledge (ske_set_actions, the code the Sledge FMU's
    step runs)."""
    _lib.ske_set_actions(ctypes.addressof(actuation), float(edge_angle_deg), float(lean_m))
