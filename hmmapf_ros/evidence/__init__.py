"""Per-camera image evidence: silhouettes from a background model, and edge maps (section 6.1)."""

from hmmapf_ros.evidence.extractor import (CameraEvidence, decode_reduction, EvidenceExtractor,
                                           EvidenceSettings)
from hmmapf_ros.evidence.maps import (check_image, clean_foreground, edge_map,
                                      edge_response_of_step, ENCODINGS, to_gray)

__all__ = ['CameraEvidence', 'check_image', 'clean_foreground', 'decode_reduction', 'edge_map',
           'edge_response_of_step', 'ENCODINGS', 'EvidenceExtractor', 'EvidenceSettings',
           'to_gray']
