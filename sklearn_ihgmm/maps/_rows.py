"""The rows of a map's state: the arrays that hold one row per component, and the kinds.

Here, below every module that reads or writes the rows, so that none of them imports
the map itself.
"""

# the state's arrays, a row per component, in the order ``_append_rows`` takes them
ROWS = ("_masses", "_means", "_covs", "_ids", "_changed", "_kinds")
OCCUPIED, FREE = 0, 1  # a component's kind (``_kinds``): a surface, or free space
