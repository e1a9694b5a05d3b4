"""tests/warm_kernels.py, the background compile conftest.py starts: it compiles what it says."""

import warm_kernels


def test_the_warm_up_compiles_the_one_and_three_dimensional_trees_and_forgetting():
    from kt import explore, kdtree

    warm_kernels.main()  # in this process: loaded from the cache the background process filled
    dims = {len(signature[0].types[6]) for signature in kdtree.knn.signatures}  # the axes tuple
    assert set(warm_kernels.DIMS) <= dims
    assert explore._fill_tree.signatures and explore._random_steps_after_transfer.signatures
