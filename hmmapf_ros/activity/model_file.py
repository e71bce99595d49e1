"""The activity model and its versioned file format (``.npz``, read with pickle disabled).

An :class:`ActivityModel` bundles everything the trackers need from training (Sec. 4-7 of
Darby, Li & Costen 2008): the PCA subspace (Eqs. 1-3), the Gaussian HMM (Sec. 5), the joint-angle
limits learned from the training data (Sec. 6.1), the standard APF's diagonal noise P
(Sec. 6.2; stored as one standard deviation per DOF) and the provenance of the training run.

File format, version 2
----------------------
A zip archive written by ``numpy.savez_compressed`` whose members are plain (non-object) numpy
arrays, so ``numpy.load(path, allow_pickle=False)`` reads it. Keys (shapes; N states, d = eta
features, S subjects, T training trials):

====================================  ===========================================================
``format``                            str, always ``'hmmapf_ros.activity_model'``
``format_version``                    int64, ``2``
``mode``                              str, ``'known'`` or ``'unknown'``
``subject``                           str, the subject id of a known-subject model, else ``''``
``subspace_subject_ids``              (S,) str
``subspace_subject_mean_poses``       (S, 31) float64, radians / metres
``subspace_mean_pose``                (31,) float64, the mean pose added on reconstruction
``subspace_epsilon_mean``             (22,) float64, epsilon_bar of Eq. 1
``subspace_components``               (22, d) float64, Phi of Eq. 1
``subspace_eigenvalues``              (22,) float64, all eigenvalues of S, decreasing (rad^2)
``hmm_means``                         (N, d) float64, mu_i
``hmm_covars``                        (N, d, d) float64, Sigma_i
``hmm_transmat``                      (N, N) float64, A_ij
``hmm_startprob``                     (N,) float64, A_i
``limits_lower``, ``limits_upper``    (31,) float64, joint-angle limits (+-inf = none)
``noise_std``                         (31,) float64, sqrt of the diagonal of P (rad, metres);
                                      entries 3-5 in the heading frame: forward, left, up
``noise_fps``                         float64, the frame rate `noise_std` refers to (Hz)
``provenance_training_trials``        (T,) str, trial names
``provenance_training_frames``        int64, frames used
``provenance_settings_json``          str, the TrainingSettings as JSON
``provenance_seed``                   int64
``provenance_package_version``        str (``'unknown'`` if not installed)
``provenance_created_utc``            str, ISO 8601
``provenance_log_likelihood_history`` (n_iter,) float64, per Baum-Welch iteration
``provenance_final_log_likelihood``   float64, under the fitted parameters
``provenance_n_iter``                 int64
``provenance_converged``              bool
``provenance_training_time_s``        float64
``checksum``                          str, SHA-256 (hex) over every other member: for each key
                                      in sorted order, the key, dtype string, shape and the
                                      C-order bytes
====================================  ===========================================================

Loading checks the format tag, the version, the presence, dtype kind and shape of every member,
and the checksum; any failure raises :class:`hmmapf_ros.errors.ModelFileError`.

Version 1 (read and converted)
------------------------------
Version 1 has the same members, but its ``noise_std[3:6]`` is the translation noise along the
world's x, y and z axes, learned from training walks that all went one way. Loading converts it
to the heading frame: with h the training walks' mean heading (``subspace_mean_pose[2]``), the
forward and left variances are the diagonal of the world covariance turned by -h::

    forward^2 = cos(h)^2 sx^2 + sin(h)^2 sy^2,    left^2 = sin(h)^2 sx^2 + cos(h)^2 sy^2

(up = sz). This is exact for walks along one direction, as the shipped version 1 models' were.
:meth:`ActivityModel.save` always writes version 2; ``format_version_read`` says which version
a loaded model came from. Other versions are refused.
"""

from dataclasses import dataclass
import datetime
import hashlib
import io
import json
import os
from pathlib import Path
import tempfile
import zipfile
import zlib

import numpy as np

from hmmapf_ros.activity.hmm import GaussianHMM
from hmmapf_ros.activity.subspace import N_DOF, PcaSubspace
from hmmapf_ros.errors import ConfigError, HmmapfError, ModelFileError

FORMAT_TAG = 'hmmapf_ros.activity_model'
FORMAT_VERSION = 2
#: Older versions :meth:`ActivityModel.load` converts (see the module docstring).
CONVERTED_VERSIONS = (1,)
MODES = ('known', 'unknown')

_STR_KEYS = ('format', 'mode', 'subject', 'subspace_subject_ids', 'provenance_training_trials',
             'provenance_settings_json', 'provenance_package_version', 'provenance_created_utc',
             'checksum')
_INT_KEYS = ('format_version', 'provenance_training_frames', 'provenance_seed',
             'provenance_n_iter')
_FLOAT_KEYS = ('subspace_subject_mean_poses', 'subspace_mean_pose', 'subspace_epsilon_mean',
               'subspace_components', 'subspace_eigenvalues', 'hmm_means', 'hmm_covars',
               'hmm_transmat', 'hmm_startprob', 'limits_lower', 'limits_upper', 'noise_std',
               'noise_fps', 'provenance_log_likelihood_history',
               'provenance_final_log_likelihood', 'provenance_training_time_s')
_BOOL_KEYS = ('provenance_converged',)
_ALL_KEYS = _STR_KEYS + _INT_KEYS + _FLOAT_KEYS + _BOOL_KEYS


def package_version():
    """Return the installed hmmapf_ros version, or 'unknown'."""
    try:
        from importlib.metadata import version, PackageNotFoundError
        try:
            return version('hmmapf_ros')
        except PackageNotFoundError:
            return 'unknown'
    except ImportError:  # pragma: no cover
        return 'unknown'


def utc_now_iso():
    """Return the current UTC time as an ISO 8601 string (seconds)."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')


def _readonly(a, dtype=np.float64):
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Provenance:
    """How a model was trained.

    Attributes
    ----------
    training_trials : tuple of str
        Names of the trials used (e.g. '35_02').
    training_frames : int
        Number of frames used.
    settings_json : str
        The training settings as a JSON object (see :attr:`settings`).
    seed : int
        Seed of the training run.
    package_version : str
    created_utc : str
        ISO 8601 creation time.
    log_likelihood_history : numpy.ndarray, shape (n_iter,)
        Baum-Welch log-likelihood per iteration (nats).
    final_log_likelihood : float
        Log-likelihood of the training data under the fitted HMM.
    n_iter : int
    converged : bool
    training_time_s : float
    """

    training_trials: tuple
    training_frames: int
    settings_json: str
    seed: int
    package_version: str
    created_utc: str
    log_likelihood_history: np.ndarray
    final_log_likelihood: float
    n_iter: int
    converged: bool
    training_time_s: float

    def __post_init__(self):
        object.__setattr__(self, 'training_trials', tuple(str(t) for t in self.training_trials))
        object.__setattr__(self, 'log_likelihood_history',
                           _readonly(self.log_likelihood_history).reshape(-1))
        try:
            json.loads(self.settings_json)
        except (TypeError, ValueError):
            raise ConfigError(f'settings_json must be a JSON string, got '
                              f'{self.settings_json!r}') from None

    @property
    def settings(self):
        """dict: the training settings decoded from JSON."""
        return json.loads(self.settings_json)


@dataclass(frozen=True, eq=False)
class ActivityModel:
    """A trained activity model: subspace, HMM, limits, noise P, provenance.

    Attributes
    ----------
    mode : str
        'known' (one subject's walking; reconstruction with their mean pose) or 'unknown'
        (several subjects; the circular average of their mean poses).
    subject : str or None
        The subject id for a known-subject model, None for an unknown-subject one.
    subspace : PcaSubspace
        Eqs. 1-3.
    hmm : GaussianHMM
        The fitted HMM over the eta-D features (treat as read-only).
    joint_lower, joint_upper : numpy.ndarray, shape (31,)
        Joint-angle limits (radians; -inf/+inf where there is none: the global heading and
        translation). Each angular interval is about the model's mean pose and may extend past
        +-pi; an angle a lies inside iff ``wrap(a - lower) <= upper - lower`` taken modulo
        2 pi, see :func:`hmmapf_ros.activity.training.within_limits`.
    noise_std : numpy.ndarray, shape (31,)
        The standard APF's diagonal noise P as one standard deviation per DOF (radians,
        metres for 3-5) at `noise_fps`: half the largest inter-frame change of that DOF in the
        training trials (Sec. 6.2), so ``P = diag(noise_std**2)``. Entries 3-5 are the
        translation's (forward, left, up) in the pose's heading frame
        (:func:`hmmapf_ros.activity.training.learn_noise_std`).
    noise_fps : float
        Frame rate of the training trials that `noise_std` refers to (Hz).
    provenance : Provenance
    format_version_read : int
        The file format version the model was loaded from (converted when older than
        :data:`FORMAT_VERSION`); :data:`FORMAT_VERSION` for a model made in memory.
    """

    mode: str
    subject: object
    subspace: PcaSubspace
    hmm: GaussianHMM
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    noise_std: np.ndarray
    noise_fps: float
    provenance: Provenance
    format_version_read: int = FORMAT_VERSION

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f'mode must be one of {MODES}, got {self.mode!r}')
        if self.mode == 'known':
            if not self.subject:
                raise ConfigError('a known-subject model needs a subject id, got '
                                  f'{self.subject!r}')
            object.__setattr__(self, 'subject', str(self.subject))
            if self.subject not in self.subspace.subject_ids:
                raise ConfigError(f'subject {self.subject!r} is not among the subspace '
                                  f'subjects {self.subspace.subject_ids}')
        elif self.subject not in (None, ''):
            raise ConfigError(f'an unknown-subject model has no subject, got {self.subject!r}')
        else:
            object.__setattr__(self, 'subject', None)
        for name in ('joint_lower', 'joint_upper', 'noise_std'):
            a = _readonly(getattr(self, name))
            if a.shape != (N_DOF,):
                raise ConfigError(f'{name} must have shape ({N_DOF},), got {a.shape}')
            object.__setattr__(self, name, a)
        if np.any(np.isnan(self.joint_lower)) or np.any(np.isnan(self.joint_upper)) or \
                np.any(self.joint_lower > self.joint_upper):
            raise ConfigError('joint limits must be non-NaN with lower <= upper')
        if not np.all(np.isfinite(self.noise_std)) or np.any(self.noise_std < 0):
            raise ConfigError('noise_std must be finite and >= 0')
        # One standard deviation of a frame's change: more than half a turn of a joint or a
        # metre of the pelvis is no walking model (the shipped ones: < 0.3 rad, < 0.05 m).
        rotations = np.delete(np.arange(N_DOF), [3, 4, 5])
        implausible = [f'{i}: {self.noise_std[i]:.3g} rad' for i in rotations
                       if self.noise_std[i] > np.pi] + [
            f'{i}: {self.noise_std[i]:.3g} m' for i in (3, 4, 5) if self.noise_std[i] > 1.0]
        if implausible:
            raise ConfigError(f'noise_std is implausible for a frame of walking (at most pi rad '
                              f'for a rotation, 1 m for the pelvis position): DOF '
                              f'{", ".join(implausible)}')
        if not np.isfinite(self.noise_fps) or self.noise_fps <= 0:
            raise ConfigError(f'noise_fps must be > 0, got {self.noise_fps!r}')
        object.__setattr__(self, 'noise_fps', float(self.noise_fps))
        if self.hmm.n_features != self.subspace.eta:
            raise ConfigError(f'the HMM emits {self.hmm.n_features}-D features but the '
                              f'subspace keeps eta = {self.subspace.eta}')

    @property
    def eta(self):
        """int: number of principal components (the HMM's feature dimension)."""
        return self.subspace.eta

    @property
    def n_states(self):
        """int: number of HMM states."""
        return self.hmm.n_states

    @property
    def noise_covariance(self):
        """numpy.ndarray, shape (31, 31): the diagonal noise P = diag(noise_std**2)."""
        return np.diag(self.noise_std ** 2)

    def joint_limits(self):
        """Return the limits as a :class:`hmmapf_ros.body.JointLimits`."""
        from hmmapf_ros.body import JointLimits
        return JointLimits(lower=self.joint_lower.copy(), upper=self.joint_upper.copy())

    # ---------------------------------------------------------------- file i/o
    def _arrays(self):
        s, h, p = self.subspace, self.hmm, self.provenance
        return {
            'format': np.array(FORMAT_TAG),
            'format_version': np.array(FORMAT_VERSION, dtype=np.int64),
            'mode': np.array(self.mode),
            'subject': np.array(self.subject or ''),
            'subspace_subject_ids': np.array(s.subject_ids, dtype=str),
            'subspace_subject_mean_poses': s.subject_mean_poses,
            'subspace_mean_pose': s.mean_pose,
            'subspace_epsilon_mean': s.epsilon_mean,
            'subspace_components': s.components,
            'subspace_eigenvalues': s.eigenvalues,
            'hmm_means': h.means_,
            'hmm_covars': h.covars_,
            'hmm_transmat': h.transmat_,
            'hmm_startprob': h.startprob_,
            'limits_lower': self.joint_lower,
            'limits_upper': self.joint_upper,
            'noise_std': self.noise_std,
            'noise_fps': np.array(self.noise_fps, dtype=np.float64),
            'provenance_training_trials': np.array(p.training_trials, dtype=str).reshape(-1),
            'provenance_training_frames': np.array(p.training_frames, dtype=np.int64),
            'provenance_settings_json': np.array(p.settings_json),
            'provenance_seed': np.array(p.seed, dtype=np.int64),
            'provenance_package_version': np.array(p.package_version),
            'provenance_created_utc': np.array(p.created_utc),
            'provenance_log_likelihood_history': p.log_likelihood_history,
            'provenance_final_log_likelihood': np.array(p.final_log_likelihood, np.float64),
            'provenance_n_iter': np.array(p.n_iter, dtype=np.int64),
            'provenance_converged': np.array(bool(p.converged)),
            'provenance_training_time_s': np.array(p.training_time_s, dtype=np.float64),
        }

    def save(self, path):
        """Write the model to `path` (format version 2), atomically.

        Parameters
        ----------
        path : str or os.PathLike
            Destination; written exactly as given (no '.npz' is appended).
        """
        arrays = self._arrays()
        arrays['checksum'] = np.array(_checksum(arrays))
        path = Path(path)
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else '.',
                                   prefix='.' + path.name, suffix='.tmp')
        try:
            with os.fdopen(fd, 'wb') as fh:
                fh.write(buf.getvalue())
            # mkstemp creates the file 0600; give it the usual permissions under the umask.
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path):
        """Read a model written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike

        Returns
        -------
        ActivityModel

        Raises
        ------
        ModelFileError
            The file is missing, not an npz archive, truncated or corrupt, of another format
            or version, or holds inconsistent contents.
        """
        data = _read_npz(path)
        return _from_arrays(data, path)


def _checksum(arrays):
    h = hashlib.sha256()
    for key in sorted(k for k in arrays if k != 'checksum'):
        a = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(a.dtype.str.encode())
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _read_npz(path):
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f'activity model file {str(path)!r} does not exist')
    try:
        # Open the file ourselves: np.load(path) leaks its handle when the zip is unreadable.
        with open(path, 'rb') as fh:
            z = np.load(fh, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ModelFileError(f'{str(path)!r} is not an npz archive (an activity model '
                                     'file is a zip of .npy members)')
            with z:
                return {k: z[k] for k in z.files}
    except ModelFileError:
        raise
    except (OSError, ValueError, EOFError, KeyError, TypeError, zipfile.BadZipFile,
            zlib.error, NotImplementedError) as e:
        raise ModelFileError(f'{str(path)!r} is not a readable npz archive (truncated or '
                             f'corrupt?): {type(e).__name__}: {e}') from None


def _from_arrays(data, path):
    where = repr(str(path))
    if 'format' not in data or data['format'].dtype.kind != 'U' or \
            str(data['format']) != FORMAT_TAG:
        raise ModelFileError(f'{where} is an npz archive but not an hmmapf_ros activity model '
                             f'(no format tag {FORMAT_TAG!r}; keys {sorted(data)[:8]})')
    if 'format_version' not in data or data['format_version'].dtype.kind not in 'iu' or \
            data['format_version'].shape != ():
        raise ModelFileError(f'{where}: missing or malformed format_version')
    version = int(data['format_version'])
    if version != FORMAT_VERSION and version not in CONVERTED_VERSIONS:
        raise ModelFileError(f'{where} has activity-model format version {version}; this '
                             f'library reads version {FORMAT_VERSION} and converts '
                             f'{", ".join(map(str, CONVERTED_VERSIONS))} (retrain it with '
                             'train_model)')
    missing = [k for k in _ALL_KEYS if k not in data]
    if missing:
        raise ModelFileError(f'{where} lacks the members {missing}')
    extra = [k for k in data if k not in _ALL_KEYS]
    if extra:
        raise ModelFileError(f'{where} has unexpected members {extra}')
    kinds = {**{k: 'U' for k in _STR_KEYS}, **{k: 'iu' for k in _INT_KEYS},
             **{k: 'f' for k in _FLOAT_KEYS}, **{k: 'b' for k in _BOOL_KEYS}}
    for k, kind in kinds.items():
        if data[k].dtype.kind not in kind:
            raise ModelFileError(f'{where}: member {k!r} has dtype {data[k].dtype}, expected '
                                 f'kind {kind!r}')
    if str(data['checksum']) != _checksum(data):
        raise ModelFileError(f'{where}: checksum mismatch, the file is corrupt')
    try:
        subspace = PcaSubspace(
            subject_ids=tuple(data['subspace_subject_ids'].tolist()),
            subject_mean_poses=data['subspace_subject_mean_poses'],
            mean_pose=data['subspace_mean_pose'],
            epsilon_mean=data['subspace_epsilon_mean'],
            components=data['subspace_components'],
            eigenvalues=data['subspace_eigenvalues'])
        settings = json.loads(str(data['provenance_settings_json']))
        hmm_kwargs = {}
        if isinstance(settings, dict) and 'reg_covar' in settings:
            hmm_kwargs['reg_covar'] = float(settings['reg_covar'])
        hmm = GaussianHMM.from_params(data['hmm_means'], data['hmm_covars'],
                                      data['hmm_transmat'], data['hmm_startprob'],
                                      **hmm_kwargs)
        provenance = Provenance(
            training_trials=tuple(data['provenance_training_trials'].tolist()),
            training_frames=int(data['provenance_training_frames']),
            settings_json=str(data['provenance_settings_json']),
            seed=int(data['provenance_seed']),
            package_version=str(data['provenance_package_version']),
            created_utc=str(data['provenance_created_utc']),
            log_likelihood_history=data['provenance_log_likelihood_history'],
            final_log_likelihood=float(data['provenance_final_log_likelihood']),
            n_iter=int(data['provenance_n_iter']),
            converged=bool(data['provenance_converged']),
            training_time_s=float(data['provenance_training_time_s']))
        noise_std = np.array(data['noise_std'], dtype=np.float64)
        if version == 1 and noise_std.shape == (N_DOF,):
            noise_std = _world_noise_to_heading_frame(noise_std, subspace.mean_pose[2])
        return ActivityModel(
            mode=str(data['mode']), subject=str(data['subject']) or None, subspace=subspace,
            hmm=hmm, joint_lower=data['limits_lower'], joint_upper=data['limits_upper'],
            noise_std=noise_std, noise_fps=float(data['noise_fps']),
            provenance=provenance, format_version_read=version)
    except (HmmapfError, TypeError, ValueError) as e:
        raise ModelFileError(f'{where} holds an inconsistent activity model: {e}') from None


def _world_noise_to_heading_frame(noise_std, heading_rad):
    """Version 1's world-axis translation noise as (forward, left, up) (module docstring)."""
    out = np.array(noise_std, dtype=np.float64, copy=True)
    c2, s2 = np.cos(heading_rad) ** 2, np.sin(heading_rad) ** 2
    var_x, var_y = out[3] ** 2, out[4] ** 2
    out[3] = np.sqrt(c2 * var_x + s2 * var_y)
    out[4] = np.sqrt(s2 * var_x + c2 * var_y)
    return out
