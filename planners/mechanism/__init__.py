"""The mechanism: the allocation pipeline, the Clarke-pivot transfers, the strategyproof range
(P6) and :func:`planners.run`, which chains them with the execution and the safety check."""
