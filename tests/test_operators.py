import numpy as np

from skelevo.operators import choose_replaced, clip, clone, clones_count, mutate, rank


def test_rank_puts_the_lowest_fitness_first_and_keeps_ties_in_index_order():
    assert rank(np.array([0.5, 0.0, 2.0, 0.0])).tolist() == [1, 3, 0, 2]


def test_a_clone_equals_its_parent_before_mutation():
    population = np.arange(12.0).reshape(4, 3)
    cloned = clone(population, parent=2, targets=np.array([0, 3]))
    assert (cloned[0] == population[2]).all() and (cloned[3] == population[2]).all()


def test_elites_pass_unchanged_through_cloning():
    population = np.arange(12.0).reshape(4, 3)
    cloned = clone(population, parent=2, targets=np.array([0]))
    assert (cloned[1:] == population[1:]).all()


def test_mutation_with_zero_sigma_is_the_identity():
    genomes = np.random.default_rng(0).uniform(0, 5, size=(5, 4))
    assert (mutate(np.random.default_rng(1), genomes, np.zeros(4)) == genomes).all()


def test_mutation_is_additive_gaussian_noise_with_the_given_sigma():
    genomes = np.zeros((20000, 2))
    noise = mutate(np.random.default_rng(2), genomes, np.array([1.0, 3.0]))
    assert np.allclose(noise.mean(axis=0), 0.0, atol=0.05)
    assert np.allclose(noise.std(axis=0), [1.0, 3.0], rtol=0.03)


def test_clipping_keeps_every_gene_in_its_feasible_interval():
    genomes = np.random.default_rng(3).normal(0, 10, size=(100, 3))
    alpha, beta = np.array([0.0, -1.0, 2.0]), np.array([1.0, 1.0, 5.0])
    clipped = clip(genomes, alpha, beta)
    assert (clipped >= alpha).all() and (clipped <= beta).all()


def test_the_number_of_clones_grows_with_the_iterations_as_in_table_two():
    assert [clones_count(nu, 10, 1.0) for nu in range(1, 13)] == [1, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9]


def test_the_worst_are_replaced_never_the_best_nor_a_standing_skeleton():
    fitness = np.array([0.0, 3.0, 0.0, 1.0, 2.0])
    standing = fitness == 0
    order = rank(fitness)
    assert choose_replaced(order, standing, 2, protect_standing=True).tolist() == [1, 4]
    assert choose_replaced(order, standing, 10, protect_standing=True).tolist() == [1, 3, 4]
    assert 0 not in choose_replaced(order, standing, 10, protect_standing=False).tolist()
