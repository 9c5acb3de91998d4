"""Unsupervised discovery of recurrent music and dance patterns and their co-occurrence
(thesis ch. 4, §2.1–2.2).

:class:`ParallelHMM` is the parallel left-to-right HMM of Fig. 2.3: ``n_branches`` branches
λ_1..λ_M, each a :class:`~livedance.learn.hmm.LeftToRightHMM` of ``n_states`` states (the one
shared builder), entered at their first state and left from their last.  Viterbi decoding of a
feature stream through it (eq. 4.2) cuts the stream into segments ε_l, each explained by one
branch m_l; the frame labels ℓ_t (eq. 4.4) are the branch of the segment holding frame t.

Training is unsupervised (the thesis used HTK, which it does not describe): the standardised
(optionally whitened-PCA) frames are cut into chunks of ``2 × n_states`` frames, the chunks are
clustered (k-means on the means of their two halves) and each cluster seeds a branch by uniform
segmentation; then segmental k-means (Viterbi training) alternates (a) a Viterbi segmentation
of every stream through the whole parallel model and (b) re-estimation of every state's
Gaussian and self-loop, the branch priors and the last states' exits from that alignment, until
the per-frame log-likelihood α stops improving.  A branch left without segments is re-seeded
with half of the largest branch's segments.

The number of branches is chosen with the thesis' two fitness measures (:func:`select_branches`,
Fig. 4.1): α = (1/T) log P(F | Λ) (eq. 4.5), which grows with M, and β, the mean log-likelihood
margin of each segment's best branch over its second best (eqs. 4.6–4.7), which shrinks as the
patterns split into similar ones; M is taken where the two curves, each normalised to [0, 1]
over the candidates, cross.

The correlation analysis (§4.2) is the co-occurrence matrix of two label streams on a common
frame grid (:func:`cooccurrence`: row percentages as in Tables 4.1–4.6), with two measures the
thesis does not give but a reader needs to judge a table: the mutual information between the
streams and its distribution when one stream is circularly shifted against the other
(:func:`shift_test`: the co-occurrence chance would give), and the agreement of a discovered
labelling with known labels (:func:`label_agreement`: NMI and purity against, e.g., the
expert's figure labels).

Streaming: :class:`OnlineSegmenter` (a :class:`~livedance.stream.Stage`) runs the same Viterbi
frame by frame and emits a segment as soon as every surviving path agrees on it
(convergence-point traceback), so block-by-block feeding gives exactly the whole-stream
segmentation.

The package's modules (under ``livedance.learn.discovery``): ``model`` (:class:`ParallelHMM`,
its training and decoding, and :class:`OnlineSegmenter`) on ``viterbi`` (the Viterbi helpers
and :class:`Segmentation`), ``selection`` (choosing M), ``statistics`` (co-occurrence, mutual
information, the chance tests), ``streams`` (a danced piece's music and motion streams),
``analysis`` (the whole analysis of a style) and ``report`` (its text).
"""

from livedance.learn.discovery.analysis import PAIRS, STREAMS, analyse
from livedance.learn.discovery.model import OnlineSegmenter, ParallelHMM
from livedance.learn.discovery.report import format_report, pattern_names
from livedance.learn.discovery.selection import (
    BranchSelection,
    crossing,
    min_max_normalise,
    select_branches,
)
from livedance.learn.discovery.statistics import (
    cooccurrence,
    label_agreement,
    mutual_information,
    row_percentages,
    shift_test,
)
from livedance.learn.discovery.streams import (
    BODY_PARTS,
    PieceStreams,
    corpus_pieces,
    piece_streams,
)
from livedance.learn.discovery.viterbi import Segmentation

__all__ = [
    "BODY_PARTS",
    "PAIRS",
    "STREAMS",
    "BranchSelection",
    "OnlineSegmenter",
    "ParallelHMM",
    "PieceStreams",
    "Segmentation",
    "analyse",
    "cooccurrence",
    "corpus_pieces",
    "crossing",
    "format_report",
    "label_agreement",
    "min_max_normalise",
    "mutual_information",
    "pattern_names",
    "piece_streams",
    "row_percentages",
    "select_branches",
    "shift_test",
]
