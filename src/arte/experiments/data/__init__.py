"""The data layer the studies share: the costmap file format (`costmaps`) and a costmap's score
against the truth (`scoring`). The sample-set cache and the probe's truth are the runners'
(`arte.runners.samples`, `arte.runners.truth`), the records' JSON codec the sweep engine's
(`arte.sweep.records`), the statistics the metrics' (`arte.metrics.stats`).

Import the modules themselves (`from arte.experiments.data.scoring import score`): this
package imports none of them, so that a study pays only for what it uses.
"""
