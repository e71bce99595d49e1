"""The track status, one definition for the library, the node and the evaluation."""

from enum import Enum


class TrackStatus(str, Enum):
    """What the tracker made of a synchronised set.

    The members are strings (``TrackStatus.TRACKING == 'tracking'``), so results stay readable
    in logs and JSON; :attr:`code` is the value of the matching ``hmmapf_ros/PoseEstimate``
    constant (``STATUS_TRACKING`` = 3, ...), which a test keeps equal.
    """

    WAITING_FOR_BACKGROUND = 'waiting_for_background'   # learning the background model
    NO_PERSON = 'no_person'                             # no person seen in the foreground
    INITIALISING = 'initialising'                       # searching for the person's pose
    TRACKING = 'tracking'                               # the filter follows the person
    LOST = 'lost'                                       # lost; re-initialising on next sets

    @property
    def code(self):
        """int: the PoseEstimate.STATUS_* value."""
        return list(TrackStatus).index(self)

    @classmethod
    def from_code(cls, code):
        """The status of a PoseEstimate.status value (ValueError if there is none)."""
        members = list(cls)
        if not 0 <= int(code) < len(members):
            raise ValueError(f'no track status has code {code}')
        return members[int(code)]

    def __str__(self):
        return self.value
