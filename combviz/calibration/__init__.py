"""Model fitting: ``combviz calibrate`` fits a session's free parameters to target loads and
velocities (calibrate), and keeps the ensemble of parameter sets that fit within the
tolerance, whose members give each figure's band (ensemble). Each fit's runs go through the
studies' Dask machinery (``combviz.studies``)."""
