"""The fleet view: a read-only web page of the fleet against its plan (``gcs-tau view LOGDIR``, ``gcs-tau fly --view``).

:mod:`gcs_tau.view.state` says what the page shows (the :class:`~gcs_tau.view.state.ViewState`
source interface and the plan's drawing), :mod:`gcs_tau.view.replay` replays a flight log
through it, :mod:`gcs_tau.view.live` shows a flight in progress through it,
:mod:`gcs_tau.view.server` serves it (standard library ``http.server`` in a thread; the fleet
pushed to the page as server-sent events by :mod:`gcs_tau.view.stream`), :mod:`gcs_tau.view.page` is the page. During a flight the serving is in
the view's own process (:mod:`gcs_tau.view.process`), fed by the flight through
:mod:`gcs_tau.view.feed`.
"""
