"""The shipped soil fits (`S60F_<soil>.json`, written by experiments/make_fits.py), installed as
the package data of `iartec_jax.fits`; read them with `iartec_jax.soil.lookup.shipped_fit(name)`."""
