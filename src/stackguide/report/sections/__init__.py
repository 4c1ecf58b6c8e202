"""The report's sections, one module each: a function from the loaded inputs to its blocks
(``report.document``) and the numbers it printed (for ``numbers.json``)."""
