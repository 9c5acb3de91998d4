"""The thesis' subjective A/B evaluation (§6.4.2, Tables 6.3 and 6.4) as a kit for a browser.

``livedance abtest make`` lays out A/B pairs of ~15-s segments on bar lines
(:mod:`~livedance.abtest.layout`, conditions from :mod:`~livedance.abtest.conditions`), renders
every condition of every segment the same way (:mod:`~livedance.abtest.make`, through
:mod:`~livedance.abtest.render`, the one module that touches the dance pipeline) and writes a
blind manifest (:mod:`~livedance.abtest.manifest`).  ``livedance abtest serve`` runs the test
in a browser (:mod:`~livedance.abtest.server`), ``livedance abtest report`` makes Table 6.4
(:mod:`~livedance.abtest.report`).
"""
