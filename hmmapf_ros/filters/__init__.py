"""The trackers: annealing, resampling, crossover, standard APF and HMM-APF (Sec. 6)."""

from hmmapf_ros.filters.apf import (
    AnnealedParticleFilter, Estimate, FILTER_KINDS, FilterSettings, make_filter, marker_spread)

__all__ = ['AnnealedParticleFilter', 'Estimate', 'FILTER_KINDS', 'FilterSettings',
           'make_filter', 'marker_spread']
