"""The data layer the studies share: the sample-set cache (`samples`), probe truth (`truth`),
the records' JSON codec (`records`), the costmap file format (`costmaps`), the statistics
(`stats`) and a costmap's score against the truth (`scoring`).

Import the modules themselves (`from arte.experiments.data.stats import spearman`): this
package imports none of them, so that a study pays only for what it uses.
"""
