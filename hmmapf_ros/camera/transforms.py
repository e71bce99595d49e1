"""A tree of rigid transforms between named frames, as TF holds them (pure Python, no tf2).

The tracker reads the cameras' extrinsics from ``/tf_static``: it keeps the latest
transform of every parent -> child edge (:meth:`TransformTree.set`) and asks for the pose of a
camera's optical frame in the world frame (:meth:`TransformTree.lookup`), composing the edges
along the path between the two frames, in either direction. Like tf2's buffer for static
transforms, it keeps no history: a lookup gives the latest pose (camera rigs are fixed, and
tf2 itself treats ``/tf_static`` as valid at all times). For cameras that move, the tracker
also reads ``/tf``, and takes in only the transforms :meth:`TransformTree.wanted` says can
move a camera.
"""

import numpy as np

from hmmapf_ros.camera.model import quaternion_to_matrix
from hmmapf_ros.errors import CalibrationError


class TransformTree:
    """Latest transform of every parent -> child edge; lookups along the tree (module doc)."""

    def __init__(self):
        self._edges = {}             # child -> (parent, R_parent_child, t_parent_child)

    def __len__(self):
        return len(self._edges)

    def set(self, parent, child, translation, rotation_xyzw):
        """Store the pose of ``child`` in ``parent`` (a TransformStamped's fields).

        Raises
        ------
        CalibrationError
            For a non-finite translation, a quaternion far from unit length, empty frame names
            or a frame that is its own parent.
        """
        parent, child = str(parent).lstrip('/'), str(child).lstrip('/')
        if not parent or not child or parent == child:
            raise CalibrationError(f'a transform needs two different frames, got {parent!r} -> '
                                   f'{child!r}')
        t = np.asarray(translation, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(t)):
            raise CalibrationError(f'transform {parent} -> {child}: translation must be finite')
        R = quaternion_to_matrix(rotation_xyzw)
        self._edges[child] = (parent, R, t)

    def _path_to_root(self, frame):
        path = [frame]
        while frame in self._edges:
            frame = self._edges[frame][0]
            if frame in path:
                raise CalibrationError(f'the transforms form a loop through {frame!r}')
            path.append(frame)
        return path

    def _in_root(self, path):
        """(R, t) of path[0] in path[-1] (the root of its tree)."""
        R, t = np.eye(3), np.zeros(3)
        for frame in path[:-1]:
            _, R_edge, t_edge = self._edges[frame]
            R, t = R_edge @ R, R_edge @ t + t_edge
        return R, t

    def lookup(self, target, source):
        """The pose of frame ``source`` in frame ``target``: (R, t) with p_target = R p + t.

        Raises
        ------
        CalibrationError
            When the two frames are not connected (with what is known).
        """
        target, source = str(target).lstrip('/'), str(source).lstrip('/')
        up_source, up_target = self._path_to_root(source), self._path_to_root(target)
        if up_source[-1] != up_target[-1]:
            known = sorted(self.frames())
            raise CalibrationError(f'no transform from {target!r} to {source!r}; known frames: '
                                   f'{known}')
        R_s, t_s = self._in_root(up_source)           # source in root
        R_t, t_t = self._in_root(up_target)           # target in root
        return R_t.T @ R_s, R_t.T @ (t_s - t_t)

    def frames(self):
        """set of str: every frame named by a stored transform."""
        # list() copies in one step: another thread (a TF callback) may add edges meanwhile.
        edges = list(self._edges.items())
        return {child for child, _ in edges} | {parent for _, (parent, _, _) in edges}


    def wanted(self, targets):
        """A test of which new transforms can change a lookup of the frames ``targets``.

        For a stream of transforms (``/tf``) of which only the cameras' matter: a transform
        of a frame on the way from a target up to the root of its tree can move the target; so
        can one of a frame not yet known (it may link a target to the world). A frame already
        known and on no target's way up cannot, and is not taken in again.

        Parameters
        ----------
        targets : iterable of str
            The frames looked up (the cameras' optical frames).

        Returns
        -------
        callable
            ``wanted(child_frame) -> bool``, for the tree as it is now.
        """
        on_the_way = set()
        for frame in list(targets):
            try:
                on_the_way.update(self._path_to_root(str(frame).lstrip('/')))
            except CalibrationError:        # a loop: let everything through to mend it
                return lambda child: True
        known = set(self._edges)
        return lambda child: (str(child).lstrip('/') in on_the_way
                              or str(child).lstrip('/') not in known)
