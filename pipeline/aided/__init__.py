"""GNSS-aided navigation: the ``[aiding]`` section (:mod:`.config`), the closed-loop covariance
(LinCov) of an error-state Kalman filter built on the project's own error model
(:mod:`.lincov`), and the ``aided`` stage with its outage statistics (:mod:`.stage`)."""
