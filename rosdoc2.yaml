## How rosdoc2 (docs.ros.org) builds this package's docs: `rosdoc2 build --package-path .`.
type: 'rosdoc2 config'
version: 1

---

settings:
    ## The site is doc/ (its conf.py, pages, and one API page per module under doc/api/).
    ## rosdoc2 runs sphinx-apidoc for every ament_python package whatever this says; doc/conf.py
    ## leaves its pages out, so that the API pages are doc/api/'s only.
    generate_package_index: true
    python_source: 'pendulum3d_ros'
    always_run_doxygen: false
    always_run_sphinx_apidoc: false
builders:
    ## Pure Python: no doxygen step.
    - sphinx: {
        name: 'pendulum3d_ros',
        sphinx_sourcedir: 'doc',
        output_dir: ''
    }
