"""The CMU-derived walking dataset: 31-DOF poses, ground-truth markers, the CMU bones.

The paper trains its activity model on MoCap frames converted to 31-DOF joint-angle vectors
(Sec. 4, the set Omega before Eq. 1) and measures tracking error against 15 MoCap joint markers
(Sec. 7). This module holds those frames for CMU subjects 07, 35 and 39 (46 walking trials at
60 Hz): per trial the fitted poses, the ground-truth markers computed from the CMU skeleton
itself (not from the fit), the fit residual, and the CMU bones for rendering.

File format (``np.savez_compressed``, loadable with ``allow_pickle=False``):

* ``format`` = 'hmmapf_ros/motion_dataset', ``version`` = 1, ``acknowledgement`` (CMU's),
* ``subjects`` (s,) str, ``limb_lengths_m`` (s, 18) float64, ``trial_names`` (t,) str,
* per trial ``<name>.subject``, ``<name>.fps``, ``<name>.poses`` (n, 31),
  ``<name>.markers`` (n, 15, 3), ``<name>.fit_residual_mm`` (n, 15), ``<name>.bone_names``,
  ``<name>.bone_ends`` (n, b, 3), ``<name>.bone_start_index`` (b,) (index of the bone whose end
  is this bone's start, -1 for the root), ``<name>.root_position`` (n, 3); the float arrays
  are stored as float32 and loaded as float64 (bones stay float32).
"""

from dataclasses import dataclass
from pathlib import Path
import zipfile

import numpy as np

from hmmapf_ros.body import N_DOF, N_MARKERS
from hmmapf_ros.errors import ConfigError, ModelFileError

DATASET_FORMAT = 'hmmapf_ros/motion_dataset'
DATASET_VERSION = 1
DEFAULT_DATASET_PATH = Path(__file__).resolve().parent.parent / 'data' / 'cmu_walk.npz'
#: Held-out test trials, one per subject: never used for training the shipped models.
HELD_OUT_TRIALS = ('07_01', '35_01', '39_01')
CMU_ACKNOWLEDGEMENT = ('The data used in this project was obtained from mocap.cs.cmu.edu. '
                       'The database was created with funding from NSF EIA-0196217.')


@dataclass(frozen=True, eq=False)
class MotionTrial:
    """One motion-capture trial converted to the 31-DOF model.

    Attributes
    ----------
    name : str
        Trial id, e.g. '07_01'.
    subject : str
        Subject id, e.g. '07'.
    fps : float
        Frame rate of the stored frames (60.0 for the shipped data).
    poses : numpy.ndarray, shape (n, 31), float64
        Fitted model states (radians; translation in metres; world z up).
    markers : numpy.ndarray, shape (n, 15, 3), float64
        Ground-truth joints from the CMU skeleton, metres, :data:`MARKER_NAMES` order.
    fit_residual_mm : numpy.ndarray, shape (n, 15), float64
        Distance between the fitted model's markers and ``markers``, millimetres.
    bone_names : tuple of str
        The CMU bones.
    bone_starts, bone_ends : numpy.ndarray, shape (n, n_bones, 3), float32
        The CMU skeleton's bones, metres.
    """

    name: str
    subject: str
    fps: float
    poses: np.ndarray
    markers: np.ndarray
    fit_residual_mm: np.ndarray
    bone_names: tuple
    bone_starts: np.ndarray
    bone_ends: np.ndarray

    def __post_init__(self):
        n = np.shape(self.poses)[0] if np.ndim(self.poses) == 2 else -1
        expect = {'poses': (n, N_DOF), 'markers': (n, N_MARKERS, 3),
                  'fit_residual_mm': (n, N_MARKERS),
                  'bone_starts': (n, len(self.bone_names), 3),
                  'bone_ends': (n, len(self.bone_names), 3)}
        for field, shape in expect.items():
            if np.shape(getattr(self, field)) != shape or n < 1:
                raise ConfigError(f'trial {self.name}: {field} must have shape {shape}, '
                                  f'got {np.shape(getattr(self, field))}')
        if not self.fps > 0:
            raise ConfigError(f'trial {self.name}: fps must be > 0, got {self.fps}')

    @property
    def n_frames(self):
        """int: Number of frames."""
        return self.poses.shape[0]


@dataclass(frozen=True, eq=False)
class MotionDataset:
    """A set of trials of several subjects, with each subject's limb lengths.

    Attributes
    ----------
    trials : dict of str -> MotionTrial
        Keyed by trial name, in file order.
    subject_lengths_m : dict of str -> numpy.ndarray, shape (18,)
        Limb lengths L0..L17 per subject, metres.
    acknowledgement : str
        The data source's required acknowledgement.
    """

    trials: dict
    subject_lengths_m: dict
    acknowledgement: str = CMU_ACKNOWLEDGEMENT

    def __post_init__(self):
        for trial in self.trials.values():
            if trial.subject not in self.subject_lengths_m:
                raise ConfigError(f'trial {trial.name}: no limb lengths for subject '
                                  f'{trial.subject!r}')

    @property
    def subjects(self):
        """tuple of str: Sorted subject ids."""
        return tuple(sorted(self.subject_lengths_m))

    def limb_lengths_m(self, subject):
        """Return the subject's limb lengths (18,), metres."""
        try:
            return np.array(self.subject_lengths_m[subject], dtype=np.float64)
        except KeyError:
            raise ConfigError(f'unknown subject {subject!r}; have {list(self.subjects)}') \
                from None

    def trials_of(self, subject):
        """Return the subject's trials (list of MotionTrial, file order)."""
        if subject not in self.subject_lengths_m:
            raise ConfigError(f'unknown subject {subject!r}; have {list(self.subjects)}')
        return [t for t in self.trials.values() if t.subject == subject]


def save_motion_dataset(path, dataset):
    """Write a dataset to a compressed ``.npz`` file (the format of the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
    dataset : MotionDataset
    """
    subjects = dataset.subjects
    arrays = {
        'format': np.array(DATASET_FORMAT), 'version': np.array(DATASET_VERSION),
        'acknowledgement': np.array(dataset.acknowledgement),
        'subjects': np.array(subjects, dtype=str),
        'limb_lengths_m': np.array([dataset.limb_lengths_m(s) for s in subjects]),
        'trial_names': np.array(list(dataset.trials), dtype=str),
    }
    for name, t in dataset.trials.items():
        starts = np.asarray(t.bone_starts, dtype=np.float32)
        ends = np.asarray(t.bone_ends, dtype=np.float32)
        # Each bone starts where another ends (or at the root): store the index, not the data.
        index = np.full(len(t.bone_names), -1, dtype=np.int16)
        for b in range(len(t.bone_names)):
            for cand in np.flatnonzero(np.all(ends[0] == starts[0, b], axis=-1)):
                if cand != b and np.array_equal(ends[:, cand], starts[:, b]):
                    index[b] = cand
                    break
        roots = np.flatnonzero(index < 0)
        root = starts[:, roots[0]] if roots.size else np.zeros((t.n_frames, 3), np.float32)
        if roots.size and not all(np.array_equal(starts[:, r], root) for r in roots):
            raise ConfigError(f'trial {name}: bones that start at no other bone must share '
                              'one root position')
        arrays.update({
            f'{name}.subject': np.array(t.subject), f'{name}.fps': np.array(float(t.fps)),
            f'{name}.poses': np.asarray(t.poses, dtype=np.float32),
            f'{name}.markers': np.asarray(t.markers, dtype=np.float32),
            f'{name}.fit_residual_mm': np.asarray(t.fit_residual_mm, dtype=np.float32),
            f'{name}.bone_names': np.array(t.bone_names, dtype=str),
            f'{name}.bone_ends': ends, f'{name}.bone_start_index': index,
            f'{name}.root_position': root,
        })
    np.savez_compressed(path, **arrays)


def load_motion_dataset(path=None):
    """Load a motion dataset file (by default the shipped ``hmmapf_ros/data/cmu_walk.npz``).

    Parameters
    ----------
    path : str or os.PathLike, optional

    Returns
    -------
    MotionDataset

    Raises
    ------
    ModelFileError
        If the file is missing, truncated, corrupt, of a foreign format or an unknown version.
    """
    path = Path(DEFAULT_DATASET_PATH if path is None else path)
    try:
        # Open the file ourselves: np.load leaks its handle when the zip is truncated.
        with open(path, 'rb') as fh:
            loaded = np.load(fh, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):
                raise ModelFileError(f'{path} is not a motion dataset: a single .npy array, '
                                     'not an .npz archive')
            with loaded as npz:
                data = {key: npz[key] for key in npz.files}
    except FileNotFoundError:
        raise ModelFileError(f'motion dataset {path} does not exist') from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ModelFileError(f'motion dataset {path} is truncated or not an .npz file: '
                             f'{exc}') from None
    fmt = str(data['format']) if 'format' in data else None
    if fmt != DATASET_FORMAT:
        raise ModelFileError(f'{path} is not a motion dataset: format {fmt!r}, '
                             f'expected {DATASET_FORMAT!r}')
    version = int(data['version']) if 'version' in data else None
    if version != DATASET_VERSION:
        raise ModelFileError(f'{path}: unsupported motion dataset version {version!r} '
                             f'(this code reads version {DATASET_VERSION})')
    try:
        subjects = [str(s) for s in data['subjects']]
        lengths = {s: np.asarray(data['limb_lengths_m'][i], dtype=np.float64)
                   for i, s in enumerate(subjects)}
        trials = {}
        for name in (str(n) for n in data['trial_names']):
            ends = data[f'{name}.bone_ends']
            index = data[f'{name}.bone_start_index'].astype(int)
            root = data[f'{name}.root_position']
            starts = np.where((index < 0)[None, :, None], root[:, None, :],
                              ends[:, np.maximum(index, 0)])
            trials[name] = MotionTrial(
                name=name, subject=str(data[f'{name}.subject']),
                fps=float(data[f'{name}.fps']),
                poses=data[f'{name}.poses'].astype(np.float64),
                markers=data[f'{name}.markers'].astype(np.float64),
                fit_residual_mm=data[f'{name}.fit_residual_mm'].astype(np.float64),
                bone_names=tuple(str(b) for b in data[f'{name}.bone_names']),
                bone_starts=starts.astype(np.float32), bone_ends=ends)
        return MotionDataset(trials=trials, subject_lengths_m=lengths,
                             acknowledgement=str(data.get('acknowledgement', '')))
    except KeyError as exc:
        raise ModelFileError(f'{path}: motion dataset lacks the array {exc}') from None
    except (ConfigError, IndexError, ValueError) as exc:
        raise ModelFileError(f'{path}: inconsistent motion dataset: {exc}') from None
